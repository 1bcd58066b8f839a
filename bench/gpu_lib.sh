# Shared by the bench/gpu_*.sh scripts (source it).
# quiet_xla: drops JAX/XLA noise from a log (missing warp, CUDA timers, XLA's multi-line
# constant-folding alarms) and keeps everything else.
quiet_xla() {
  grep -v -i -E "warp|cuda_timer|constant.fold|slow_operation|this isn't|xla has some|if you'd like|^\s*%|^$|operation took"
}
