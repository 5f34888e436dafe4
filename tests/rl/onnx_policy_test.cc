// ONNX policies: heft's export read back by heft and by an independent numpy
// evaluation of the graph (Debian's python3-onnx parses it), a peer-style
// model (opset 18, external data, a Sub/Div normalizer, Gemm + Elu) read by
// heft, and the files heft refuses.
#include "heft/rl/onnx_policy.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <cstdlib>
#include <fstream>
#include <functional>

#include <sys/wait.h>

#include <gtest/gtest.h>

#include "heft/common/rng.h"
#include "heft/onnx.pb.h"
#include "heft/rl/deployable_policy.h"
#include "tests/rl/small_learner.h"
#include "tests/testing/test_paths.h"

namespace heft {
namespace {

namespace fs = std::filesystem;

constexpr const char* kPython = "/usr/bin/python3";

// Runs tests/rl/onnx_reference.py with `args`; returns its exit status and
// puts its output in *out.
int RunReference(const std::string& args, std::string* out) {
  const std::string cmd =
      std::string(kPython) + " " + SourcePath("tests/rl/onnx_reference.py") + " " + args + " 2>&1";
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return -1;
  char buf[512];
  out->clear();
  while (std::fgets(buf, sizeof(buf), p)) *out += buf;
  const int status = ::pclose(p);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// Fails the test (with what to install) when Debian's onnx module is missing.
void RequireOnnxModule() {
  const int rc = std::system((std::string(kPython) + " -c 'import onnx, numpy' 2>/dev/null").c_str());
  ASSERT_EQ(rc, 0) << kPython << " cannot import onnx and numpy: install python3-onnx and python3-numpy "
                   << "(scripts/setup does)";
}

void WriteFloats(const std::string& path, const std::vector<float>& v) {
  std::ofstream f(path, std::ios::binary);
  f.write(reinterpret_cast<const char*>(v.data()), static_cast<std::streamsize>(v.size() * sizeof(float)));
}

// Random observations, `rows` of `dim`, some beyond the clip once
// normalized.
std::vector<float> Observations(int rows, int dim, uint64_t seed) {
  Rng rng(seed, 0);
  std::vector<float> x(static_cast<size_t>(rows) * dim);
  for (auto& v : x) v = static_cast<float>(rng.Uniform(-4, 4));
  return x;
}

std::vector<float> ActRows(DeployablePolicy* p, const std::vector<float>& obs, int rows) {
  std::vector<float> out(static_cast<size_t>(rows) * p->action_dim());
  for (int r = 0; r < rows; ++r) {
    p->Act(obs.data() + static_cast<size_t>(r) * p->observation_dim(), out.data() + static_cast<size_t>(r) * p->action_dim());
  }
  return out;
}

// A small student + adapter as heft export receives it.
Checkpoint SmallStudent() {
  testing::SmallLearner small = testing::MakeSmallLearner();
  Checkpoint out;
  out.manifest.set_robot("g1");
  out.manifest.mutable_config()->mutable_network()->CopyFrom(small.net);
  out.manifest.set_student_layout("a test layout");
  out.tensors = small.learner->ExportDeployable();
  return out;
}

TEST(OnnxPolicy, HeftsExportActsAsItsPolicyFileAndAsNumpyEvaluatesTheGraph) {
  RequireOnnxModule();
  testing::TempDir dir;
  const Checkpoint c = SmallStudent();
  ExportDeployablePolicy(dir.File("student.policy"), c.manifest, c.tensors);
  OnnxMlpPolicy onnx = OnnxPolicyFromCheckpoint(c, "small student");
  onnx.metadata["robot"] = "g1";
  WriteOnnxPolicy(dir.File("student.onnx"), onnx);
  ASSERT_TRUE(fs::exists(dir.File("student.onnx.data")));
  EXPECT_GT(fs::file_size(dir.File("student.onnx.data")), fs::file_size(dir.File("student.onnx")));

  DeployablePolicy native = DeployablePolicy::Load(dir.File("student.policy"), GemvKernel::kBaseline);
  DeployablePolicy from_onnx = DeployablePolicy::Load(dir.File("student.onnx"), GemvKernel::kBaseline);
  ASSERT_EQ(from_onnx.observation_dim(), 30);
  ASSERT_EQ(from_onnx.latent_dim(), 16);
  ASSERT_EQ(from_onnx.action_dim(), 29);
  EXPECT_EQ(from_onnx.manifest().student_layout(), "a test layout");
  const int rows = 64;
  const std::vector<float> obs = Observations(rows, 30, 11);
  const std::vector<float> a = ActRows(&native, obs, rows);
  const std::vector<float> b = ActRows(&from_onnx, obs, rows);
  // The same weights, normalizer and kernel: the same floats.
  for (size_t i = 0; i < a.size(); ++i) ASSERT_EQ(a[i], b[i]) << "action value " << i;

  const OnnxMlpPolicy read = ReadOnnxPolicy(dir.File("student.onnx"));
  EXPECT_EQ(read.opset, 17);
  EXPECT_EQ(read.ir_version, 8);
  EXPECT_EQ(read.metadata.at("robot"), "g1");
  EXPECT_EQ(read.clip, 10.0);
  EXPECT_TRUE(IsHeftOnnxExport(dir.File("student.onnx")));

  WriteFloats(dir.File("obs.bin"), obs);
  WriteFloats(dir.File("actions.bin"), b);
  std::string out;
  const int rc = RunReference("check " + dir.File("student.onnx") + " " + dir.File("obs.bin") + " " + dir.File("actions.bin"),
                              &out);
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("max_abs_error="), std::string::npos) << out;
  std::printf("numpy reference on heft's export: %s", out.c_str());

  // Inline weights (no external data file) read the same.
  WriteOnnxPolicy(dir.File("inline.onnx"), onnx, /*external_data=*/false);
  EXPECT_FALSE(fs::exists(dir.File("inline.onnx.data")));
  DeployablePolicy inline_policy = DeployablePolicy::Load(dir.File("inline.onnx"), GemvKernel::kBaseline);
  const std::vector<float> c2 = ActRows(&inline_policy, obs, rows);
  for (size_t i = 0; i < a.size(); ++i) ASSERT_EQ(a[i], c2[i]);
}

TEST(OnnxPolicy, APeerStyleG1PolicyReadsAndMatchesNumpy) {
  RequireOnnxModule();
  testing::TempDir dir;
  std::string out;
  ASSERT_EQ(RunReference("make-peer " + dir.path(), &out), 0) << out;
  ASSERT_TRUE(fs::exists(dir.File("policy.onnx.data")));
  const OnnxMlpPolicy peer = ReadOnnxPolicy(dir.File("policy.onnx"));
  EXPECT_EQ(peer.opset, 18);
  EXPECT_EQ(peer.ir_version, 10);
  EXPECT_EQ(peer.observation_dim(), 154);
  EXPECT_EQ(peer.action_dim(), 29);
  EXPECT_EQ(peer.latent_dim(), 0);
  ASSERT_EQ(peer.actor.size(), 4u);
  EXPECT_EQ(peer.actor[0].out, 512);
  EXPECT_FALSE(std::isfinite(peer.clip));  // no Clip: not clipped
  EXPECT_FALSE(peer.has_heft_manifest);
  EXPECT_FALSE(IsHeftOnnxExport(dir.File("policy.onnx")));
  EXPECT_EQ(peer.metadata.at("anchor_body_name"), "torso_link");

  for (GemvKernel kernel : {GemvKernel::kBaseline, SelectGemvKernel()}) {
    DeployablePolicy p = DeployablePolicy::FromOnnx(peer, dir.File("policy.onnx"), kernel);
    const int rows = 32;
    const std::vector<float> obs = Observations(rows, 154, 12);
    WriteFloats(dir.File("obs.bin"), obs);
    WriteFloats(dir.File("actions.bin"), ActRows(&p, obs, rows));
    EXPECT_EQ(RunReference("check " + dir.File("policy.onnx") + " " + dir.File("obs.bin") + " " +
                               dir.File("actions.bin"),
                           &out),
              0)
        << GemvKernelName(kernel) << ": " << out;
    std::printf("numpy reference on the peer-style model, %s kernel: %s", GemvKernelName(kernel), out.c_str());
  }

  // Without heft's manifest nothing says which observation it expects.
  const std::string err = testing::ErrorOf([&] { DeployablePolicy::Load(dir.File("policy.onnx")); });
  EXPECT_NE(err.find("policy.onnx"), std::string::npos) << err;
  EXPECT_NE(err.find("heft_manifest"), std::string::npos) << err;

  // Truncated external data: named, with the sizes.
  fs::resize_file(dir.File("policy.onnx.data"), 1000);
  const std::string short_data = testing::ErrorOf([&] { ReadOnnxPolicy(dir.File("policy.onnx")); });
  EXPECT_NE(short_data.find("policy.onnx.data"), std::string::npos) << short_data;
  fs::remove(dir.File("policy.onnx.data"));
  const std::string no_data = testing::ErrorOf([&] { ReadOnnxPolicy(dir.File("policy.onnx")); });
  EXPECT_NE(no_data.find("cannot be opened"), std::string::npos) << no_data;
}

// The other constructs exporters write: MatMul + Add (bias first), Gemm
// with transB = 0, Constant nodes (value and value_float), Identity on an
// initializer, initializers listed as graph inputs (IR 3), a symbolic batch;
// and a motion-tracking export (BeyondMimic's and mjlab's exporters) with a
// time_step input and extra outputs that only index its embedded motion.
TEST(OnnxPolicy, OtherExporterConstructsAndAMotionExportReadAndMatchNumpy) {
  RequireOnnxModule();
  testing::TempDir dir;
  std::string out;
  ASSERT_EQ(RunReference("make-variants " + dir.path(), &out), 0) << out;
  for (const char* name : {"matmul_add_constants", "motion_exporter"}) {
    const std::string path = dir.File(std::string(name) + ".onnx");
    const OnnxMlpPolicy p = ReadOnnxPolicy(path);
    EXPECT_EQ(p.observation_dim(), 20) << name;
    EXPECT_EQ(p.action_dim(), 6) << name;
    EXPECT_EQ(p.input_name, "obs") << name;
    EXPECT_EQ(p.output_name, "actions") << name;
    DeployablePolicy d = DeployablePolicy::FromOnnx(p, path, GemvKernel::kBaseline);
    const int rows = 16;
    const std::vector<float> obs = Observations(rows, 20, 21);
    WriteFloats(dir.File("obs.bin"), obs);
    WriteFloats(dir.File("actions.bin"), ActRows(&d, obs, rows));
    EXPECT_EQ(RunReference("check " + path + " " + dir.File("obs.bin") + " " + dir.File("actions.bin"), &out), 0)
        << name << ": " << out;
    std::printf("numpy reference on %s: %s", name, out.c_str());
  }
}

TEST(OnnxPolicy, UnsupportedOpsAttributesTypesAndOpsetsAreErrorsNamingTheNode) {
  RequireOnnxModule();
  testing::TempDir dir;
  std::string out;
  struct Case {
    const char* kind;
    std::vector<const char*> expect;
  };
  for (const Case& c : {Case{"relu", {"op 'Relu' is not supported", "/actor/1/Relu"}},
                        Case{"elu-alpha", {"alpha 0.5", "/actor/1/Elu"}},
                        Case{"double", {"initializer 'normalizer.mean'", "DOUBLE"}},
                        Case{"opset-19", {"opset 19", "11 to 18"}}}) {
    ASSERT_EQ(RunReference(std::string("make-bad ") + dir.path() + " " + c.kind, &out), 0) << out;
    const std::string path = dir.File(std::string(c.kind) + ".onnx");
    const std::string err = testing::ErrorOf([&] { ReadOnnxPolicy(path); });
    EXPECT_NE(err.find(path), std::string::npos) << c.kind << ": " << err;
    for (const char* e : c.expect) EXPECT_NE(err.find(e), std::string::npos) << c.kind << ": " << err;
  }
}

// Files built here with heft's own messages: defects a peer exporter could
// write.
TEST(OnnxPolicy, MalformedGraphsAreRefusedWithTheirFileAndNode) {
  testing::TempDir dir;
  const Checkpoint c = SmallStudent();
  WriteOnnxPolicy(dir.File("ok.onnx"), OnnxPolicyFromCheckpoint(c, "small"), /*external_data=*/false);
  auto mutate = [&](const std::string& name, const std::function<void(onnx::ModelProto*)>& f) {
    onnx::ModelProto m;
    std::ifstream in(dir.File("ok.onnx"), std::ios::binary);
    ASSERT_TRUE(m.ParseFromIstream(&in));
    f(&m);
    std::ofstream o(dir.File(name), std::ios::binary);
    ASSERT_TRUE(m.SerializeToOstream(&o));
  };
  auto find_node = [](onnx::ModelProto* m, const std::string& op) {
    for (auto& n : *m->mutable_graph()->mutable_node()) {
      if (n.op_type() == op) return &n;
    }
    return static_cast<onnx::NodeProto*>(nullptr);
  };
  mutate("escape.onnx", [](onnx::ModelProto* m) {
    auto* t = m->mutable_graph()->mutable_initializer(0);
    t->clear_raw_data();
    t->set_data_location(onnx::TensorProto::EXTERNAL);
    auto* e = t->add_external_data();
    e->set_key("location");
    e->set_value("../../etc/passwd");
  });
  mutate("asymmetric_clip.onnx", [&](onnx::ModelProto* m) {
    for (auto& t : *m->mutable_graph()->mutable_initializer()) {
      if (t.name() == "obs_clip_min") {
        const float lo = -3;
        t.set_raw_data(std::string(reinterpret_cast<const char*>(&lo), 4));
      }
    }
  });
  mutate("transA.onnx", [&](onnx::ModelProto* m) {
    auto* a = find_node(m, "Gemm")->add_attribute();
    a->set_name("transA");
    a->set_type(onnx::AttributeProto::INT);
    a->set_i(1);
  });
  mutate("no_elu.onnx", [&](onnx::ModelProto* m) {
    auto* elu = find_node(m, "Elu");
    elu->set_op_type("Identity");
  });
  mutate("batch8.onnx", [](onnx::ModelProto* m) {
    m->mutable_graph()->mutable_input(0)->mutable_type()->mutable_tensor_type()->mutable_shape()->mutable_dim(0)->set_dim_value(8);
  });
  mutate("wide_bias.onnx", [](onnx::ModelProto* m) {
    for (auto& t : *m->mutable_graph()->mutable_initializer()) {
      if (t.name() == "adapter.0.bias") {
        t.set_dims(0, t.dims(0) + 1);
        t.mutable_raw_data()->append(4, '\0');
      }
    }
  });
  mutate("custom_domain.onnx", [&](onnx::ModelProto* m) { find_node(m, "Elu")->set_domain("com.microsoft"); });
  struct Case {
    const char* file;
    const char* expect;
  };
  for (const Case& k : {Case{"escape.onnx", "relative to the model's directory"},
                        Case{"asymmetric_clip.onnx", "must be symmetric"}, Case{"transA.onnx", "transA 1"},
                        Case{"no_elu.onnx", "without an Elu between them"}, Case{"batch8.onnx", "batch dimension 8"},
                        Case{"wide_bias.onnx", "bias 'adapter.0.bias'"},
                        Case{"custom_domain.onnx", "domain 'com.microsoft'"}}) {
    const std::string err = testing::ErrorOf([&] { ReadOnnxPolicy(dir.File(k.file)); });
    EXPECT_NE(err.find(dir.File(k.file)), std::string::npos) << k.file << ": " << err;
    EXPECT_NE(err.find(k.expect), std::string::npos) << k.file << ": " << err;
  }
  std::ofstream(dir.File("garbage.onnx")) << "not a protobuf at all \x01\x02";
  EXPECT_NE(testing::ErrorOf([&] { ReadOnnxPolicy(dir.File("garbage.onnx")); }).find("garbage.onnx"),
            std::string::npos);
  // A reduced-precision export has no ONNX form.
  Checkpoint fp16 = c;
  QuantizeDeployable(config::FLOAT16, &fp16.manifest, &fp16.tensors);
  EXPECT_NE(testing::ErrorOf([&] { OnnxPolicyFromCheckpoint(fp16, "fp16 export"); }).find("float32"),
            std::string::npos);
}

}  // namespace
}  // namespace heft
