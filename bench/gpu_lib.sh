# Shared by the bench/gpu_*.sh scripts (source it).
# quiet_xla: drops JAX/XLA noise from a log (missing warp, CUDA timers, XLA's multi-line
# constant-folding alarms) and keeps everything else.
quiet_xla() {
  grep -v -i -E "warp|cuda_timer|constant.fold|slow_operation|this isn't|xla has some|if you'd like|^\s*%|^$|operation took"
}
# share_card FILE: several processes will share the card, so each takes memory on demand
# (set XLA_PYTHON_CLIENT_MEM_FRACTION to cap each); the card's name and memory start FILE.
share_card() {
  export XLA_PYTHON_CLIENT_PREALLOCATE=false
  nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$1"
}
