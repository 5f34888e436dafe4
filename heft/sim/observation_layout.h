// Named observation blocks and their offsets. Every block's dimension is a
// function of the config (Table "Actor observation for the deployable
// student policy"), so layouts can be printed, checked and compared with a
// checkpoint's.
#pragma once

#include <string>
#include <vector>

#include "heft/env.pb.h"

namespace heft {

struct ObsBlock {
  std::string name;
  int dim = 0;
  int offset = 0;
};

class ObsLayout {
 public:
  // Appends a block; returns its offset.
  int Add(const std::string& name, int dim);
  // Appends all of `other`'s blocks with names prefixed by `prefix`.
  void Append(const std::string& prefix, const ObsLayout& other);

  int dim() const { return dim_; }
  const std::vector<ObsBlock>& blocks() const { return blocks_; }
  // Block by name; aborts if absent (names are fixed by heft, not users).
  const ObsBlock& Get(const std::string& name) const;
  bool Has(const std::string& name) const;
  // "name[dim]@offset, ..." for logs and checkpoint manifests.
  std::string Describe() const;
  // "name, name, ...": the valid names, for an error about a name that is not one.
  std::string Names() const;
  bool operator==(const ObsLayout& other) const;

 private:
  std::vector<ObsBlock> blocks_;
  int dim_ = 0;
};

// The four observation groups of the tracking environment.
struct EnvObsLayouts {
  // Deployable student actor input: S_prop + S_raw with H_s steps.
  ObsLayout student;
  // Teacher actor input: same signals with H_t steps.
  ObsLayout teacher;
  // Privileged encoder input: S_clean window (H_t) + S_priv (tracking
  // errors, contacts, payload state, randomization values).
  ObsLayout privileged;
  // Critic input: teacher ("actor/"), privileged ("priv/") and
  // critic-only variables ("critic/").
  ObsLayout critic;
  // observation.encoder_hidden_blocks: privileged blocks the encoder sees
  // as 0 after normalization (the critic still reads them).
  std::vector<ObsBlock> encoder_hidden;
};

// The privileged columns of layouts.encoder_hidden, in order.
std::vector<int> EncoderHiddenColumns(const EnvObsLayouts& layouts);

// Adds the reference blocks for `steps` (root position/orientation command,
// target joints, joint difference, root height, gravity) with `prefix`.
void AddReferenceBlocks(const std::string& prefix, int num_steps, int num_joints, ObsLayout* layout);

EnvObsLayouts BuildObsLayouts(const config::EnvConfig& config, int num_joints, int num_keypoints);

// The teacher's proprioceptive history steps and previous-action count:
// its own (teacher_proprio_history_steps, teacher_previous_actions) where
// set, else the student's.
const google::protobuf::RepeatedField<int32_t>& TeacherHistorySteps(const config::ObservationConfig& obs);
int TeacherPreviousActions(const config::ObservationConfig& obs);

}  // namespace heft
