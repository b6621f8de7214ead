# 1,000 runs of the paper mission: the sweep throughput benchmark (issue target: < 3 min
# on 2 cores). Ten gain settings of SELOS (30) x 100 repeats.
name: paper_1000
scenarios: [../paper.yaml]
parameters:
  guidance.r_min_m: [0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.4, 1.5]
repeats: 100
