# edge-bench run bench/suites/mono.yaml   — the monocular numbers of BENCHMARKS.md (issue 3)
runs: 3
timeout_s: 300
out: results
max_diff_s: 0.01
min_poses: 3
l_max_m: 0.10
tau: 0.10
tracking_margin: 0.15
methods:
  edge-slam-mono:
    command: "{python} -m edge.cli --replay {sequence} --mono --trajectory {output} --no-publish --mask none"
    align: sim3
sequences:
  - recordings/easy_*
