"""Command-line config overrides checked before they are applied: an unknown field is one
line naming it and the known ones (``--config.foo=1``), not a traceback from inside
ml_collections' flag parser. Used by ``train.py`` and ``eval.py``."""

from __future__ import annotations

import importlib.util
import sys

import ml_collections


def load_config(path: str) -> ml_collections.ConfigDict:
    """``get_config()`` of a config file (``configs/x.py``); ``configs/x.py:text`` passes
    ``text`` to ``get_config``, as ml_collections' config flags do."""
    path, colon, argument = path.partition(":")
    spec = importlib.util.spec_from_file_location("_config_under_check", path)
    if spec is None:
        raise FileNotFoundError(f"no config file {path!r}")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.get_config(argument) if colon else module.get_config()


def _known(node):
    return sorted(node.keys()) if isinstance(node, (ml_collections.ConfigDict, dict)) else []


def unknown_override(argv, flag="config") -> str | None:
    """The first ``--{flag}.a.b=value`` in ``argv`` whose path is not in the config file
    given by ``--{flag}=path`` (or ``--{flag} path``), as an error line; None if all are
    known (or no config file is given: absl then says so). Only the fields a config holds
    can be set (ml_collections' rule), so configs hold every option a run reads (the
    evaluation's and the generator's ``env`` hold all of the clutter env's)."""
    path = None
    for i, a in enumerate(argv):
        if a.startswith(f"--{flag}="):
            path = a.split("=", 1)[1]
        elif a == f"--{flag}" and i + 1 < len(argv):
            path = argv[i + 1]
    if path is None:
        return None
    config = load_config(path)
    for a in argv:
        if not a.startswith(f"--{flag}."):
            continue
        dotted = a[len(flag) + 3 :].split("=", 1)[0]
        node, parts = config, dotted.split(".")
        for depth, key in enumerate(parts):
            if key not in _known(node):
                where = ".".join(parts[:depth]) or flag
                return f"unknown config field {dotted!r} ({a}); {where} has: {', '.join(_known(node))}"
            node = node[key]
    return None


def exit_on_unknown_override(argv=None):
    """Prints the error line and exits with status 2 when an override names an unknown field."""
    error = unknown_override(sys.argv[1:] if argv is None else argv)
    if error:
        print(f"error: {error}", file=sys.stderr)
        sys.exit(2)
