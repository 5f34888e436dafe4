// `heft bench labeler`.
#pragma once

namespace heft::cli {

struct BenchLabelerOptions {
  int clips = 24;
  // A second farm job of this many clips (0 = none): about 2.3 windows
  // each, so the default is a job of 200 or more windows.
  int large_clips = 96;
  int workers = 2;
  double seconds = 3.0;  // raw rollout measurement
  int domain_id = 68;
};
int BenchLabeler(const BenchLabelerOptions& options);

}  // namespace heft::cli
