# edge-bench run bench/suites/stereo.yaml   — the stereo numbers of BENCHMARKS.md (issue 3)
# The runtime with no mask and with the recordings' ground-truth masks (the oracle bound),
# over every committed sample, 3 runs each (the paper uses 10: --runs 10).
runs: 3
timeout_s: 300
out: results
max_diff_s: 0.01
min_poses: 3
l_max_m: 0.10
tau: 0.10
tracking_margin: 0.15
methods:
  edge-slam:
    command: "{python} -m edge.cli --replay {sequence} --trajectory {output} --no-publish {extra}"
    align: se3
    vars: {extra: "--mask none"}
  edge-slam-gtmask:
    command: "{python} -m edge.cli --replay {sequence} --trajectory {output} --no-publish {extra}"
    align: se3
    vars: {extra: "--mask gt"}
sequences:
  - recordings/static_book
  - recordings/easy_*
  - recordings/hard_*
  - recordings/veryhard_*
  - recordings/staticcam_dragon
