# Evaluation (Appendix "Evaluation Protocol"): metrics over recorded
# rollouts, the rollout runner, payload sweeps, CSV/Markdown/SVG reports.
# Torch reaches it only through heft::rl (policy.cc); headers stay torch-free.
heft_module(NAME eval
  SOURCES metrics.cc rollout.cc sweep.cc report.cc recording.cc policy.cc csv.cc precision_check.cc validation.cc
  PUBLIC_DEPS heft::sim heft::motion heft::rl_deploy heft::common heft::proto
  PRIVATE_DEPS heft::rl)
