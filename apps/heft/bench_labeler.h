// `heft bench labeler`.
#pragma once

namespace heft::cli {

struct BenchLabelerOptions {
  int clips = 16;
  int workers = 2;
  double seconds = 3.0;  // raw rollout measurement
  int domain_id = 68;
};
int BenchLabeler(const BenchLabelerOptions& options);

}  // namespace heft::cli
