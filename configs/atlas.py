"""The single-object atlas: the simulator's validity gate (``python scripts/object_atlas.py``).

Each of the 14 Table 3 objects alone on the workbench (one object per scene, 200 random
positions and yaws per object), grasped by idt, maf and pca on the same scenes. Alone, an
object has free space on every side, so a failure here is a defect of the simulator or of
the object's model, not a difference between methods. Gate: every object >= 90% for idt
and for pca (docs/results.md). One "experiment" per object (``envs.objects``: an object's
name is a set of one)."""

from envs import evaluation, objects


def get_config():
    c = evaluation.default_config()
    c.workdir = "workdirs/atlas"
    c.protocol = "paper"
    c.experiments = tuple(objects.OBJECTS)
    c.scenes = 200
    c.worlds_per_device = 200
    c.vmap_worlds = 0
    c.figure_scenes = 0
    c.env.num_objects = 1
    c.env.ray_chunks = 2
    return c
