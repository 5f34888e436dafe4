# Evaluation (Appendix "Evaluation Protocol"): metrics over recorded
# rollouts, the rollout runner, payload sweeps, CSV/Markdown/SVG reports.
# Torch reaches it only through heft::rl (policy.cc, validation.cc); heft::rl's
# headers and its own stay torch-free (validation.h returns Train's result).
heft_module(NAME eval
  SOURCES metrics.cc rollout.cc sweep.cc report.cc recording.cc policy.cc csv.cc precision_check.cc validation.cc
          peer_policy.cc
  PUBLIC_DEPS heft::sim heft::peer_observation heft::motion heft::rl_deploy heft::rl heft::common heft::proto)
