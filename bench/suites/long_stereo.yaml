# edge-bench run bench/suites/long_stereo.yaml — the paper's tables, stereo (issue 9).
# The sequences are rendered on demand, not committed: edge-bench synth --long (cache/long/).
# Methods: no mask, the geometric baseline (lk), the learned network (fp32, int8) and the
# ground-truth masks (the oracle bound). Until models/dynamic.json exists, run the others with
#   edge-bench run bench/suites/long_stereo.yaml --methods none lk gt
# Tables: python -m bench.paper_tables results/latest/results.json (after both suites).
runs: 3
timeout_s: 900
out: results
max_diff_s: 0.01
min_poses: 3
l_max_m: 0.10
tau: 0.10
tracking_margin: 0.15
methods:
  none:
    command: "{python} -m edge.cli --replay {sequence} --trajectory {output} --no-publish {extra}"
    align: se3
    vars: {extra: "--mask none"}
  lk:
    command: "{python} -m edge.cli --replay {sequence} --trajectory {output} --no-publish {extra}"
    align: se3
    vars: {extra: "--mask lk"}
  learned-fp32:
    command: "{python} -m edge.cli --replay {sequence} --trajectory {output} --no-publish {extra}"
    align: se3
    vars: {extra: "--mask model --mask-precision fp32"}
  learned-int8:
    command: "{python} -m edge.cli --replay {sequence} --trajectory {output} --no-publish {extra}"
    align: se3
    vars: {extra: "--mask model --mask-precision int8"}
  gt:
    command: "{python} -m edge.cli --replay {sequence} --trajectory {output} --no-publish {extra}"
    align: se3
    vars: {extra: "--mask gt"}
sequences:
  - cache/long/*
