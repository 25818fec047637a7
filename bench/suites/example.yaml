# edge-bench run bench/suites/example.yaml   (format: see the docstring of bench/suite.py)
#
# Relative sequence paths are relative to the current directory (run this from the repo root).
# Override from the command line: --methods NAME..., --sequences DIR..., --runs N, --out DIR,
# --timeout S.
runs: 10            # the paper uses 10 runs per method and sequence; medians are over these
timeout_s: 900      # per run; a run over it is recorded as invalid
out: results        # results/<YYYY-mm-dd_HH-MM-SS>/ and results/latest
max_diff_s: 0.01    # timestamp association, as evo
min_poses: 3        # fewer associated poses -> invalid ATE
l_max_m: 0.10       # success: ATE below this (static camera: no displacement above this)
tau: 0.10           # Penalized ATE: invalid -> (1 + tau) * max of the other methods' ATEs
tracking_margin: 0.15  # success: tracking rate >= r_gt - margin

methods:
  # The runtime (edge/run_cmd.py). {extra} is a per-method variable: add flags there.
  edge-slam:
    command: "{python} -m edge.cli --replay {sequence} --trajectory {output} --no-publish {extra}"
    align: se3
    vars: {extra: "--mask none"}
  # With the mask network, once edge-slam has a flag for it (the flag name is a guess):
  # edge-slam-masked:
  #   command: "{python} -m edge.cli --replay {sequence} --trajectory {output} --no-publish {extra}"
  #   vars: {extra: "--mask models/final.onnx"}
  # A sanity reference: the ground truth with 5 mm of noise per axis (seeded by the run index).
  # Its ATE is about 8.7 mm, its tracking rate r_gt; it shows the suite and the metrics work.
  gt-plus-noise:
    command: >-
      {python} -c "import sys, numpy as np;
      a = np.loadtxt(sys.argv[1], ndmin=2);
      a[:, 1:4] += np.random.default_rng(int(sys.argv[3])).normal(0, 0.005, (len(a), 3));
      np.savetxt(sys.argv[2], a, fmt='%.9f')"
      {sequence}/groundtruth.txt {output} {run}

sequences:
  - recordings/easy_*
  - recordings/hard_*
  - recordings/veryhard_*
  - recordings/static_book
  - recordings/staticcam_dragon
