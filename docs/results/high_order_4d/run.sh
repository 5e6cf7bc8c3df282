#!/bin/bash
# Issue 26 item 5: the drone's and Lunar Lander's 4D subsystems re-solved at high order (WENO5 +
# RK3, default warm start) beside first order (the shipped settings), fitted, and run as controllers.
# Code pinned: worktree /work/pin-6a7ee8e
cd /work/pin-6a7ee8e
export OMP_NUM_THREADS=1 PYTHONPATH=/work/pin-6a7ee8e
N=/work/main/.venv/bin/ndclf
for sys in drone lunar_lander; do
  if [ $sys = drone ]; then only="--only x_vx_thx_wx --only y_vy_thy_wy --only z_vz"; else only="--only x_vx_theta_omega --only y_vy_theta_omega"; fi
  for order in first high; do
    out=/work/hires/$sys-$order
    sets="--set output_dir=$out"
    if [ $order = high ]; then
      sets="$sets --set checkpoint_dir=$out/ckpt --set solver.scheme=weno5 --set solver.rk_order=3"
    fi
    echo "== $sys $order $(date)"
    if [ ! -f $out/solve_report.json ] && ! { [ $sys = drone ] && [ $order = first ]; }; then
      /usr/bin/time -f "solve %e s wall %U s user" $N solve configs/$sys.yaml $sets $only
    fi
    if [ $order = high ]; then
      /usr/bin/time -f "fit %e s wall %U s user" $N fit configs/$sys.yaml $sets --no-progress --overwrite
    fi
    $N control configs/$sys.yaml $sets --W sum --W max --W grid_sum --W grid_max --json $out/control.json --out-dir $out/results
  done
done
echo "== done $(date)"
