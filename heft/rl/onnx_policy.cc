#include "heft/rl/onnx_policy.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <set>

#include <google/protobuf/text_format.h>

#include "heft/common/error.h"
#include "heft/common/text_proto.h"
#include "heft/onnx.pb.h"
#include "heft/rl/shipped_manifest.h"

namespace heft {
namespace fs = std::filesystem;
namespace {

constexpr int64_t kWriteOpset = 17;
constexpr int64_t kWriteIrVersion = 8;
constexpr int64_t kMinOpset = 11;
constexpr int64_t kMaxOpset = 18;
constexpr const char* kManifestKey = "heft_manifest";

struct Tensor {
  std::vector<int64_t> dims;
  std::vector<float> values;
  int64_t numel() const {
    int64_t n = 1;
    for (int64_t d : dims) n *= d;
    return n;
  }
};

std::string DimsString(const std::vector<int64_t>& dims) {
  std::string s = "[";
  for (size_t i = 0; i < dims.size(); ++i) s += (i ? ", " : "") + std::to_string(dims[i]);
  return s + "]";
}

// An ONNX data type's name ("DOUBLE"), or its number if unknown.
std::string TypeName(int type) {
  return onnx::TensorProto::DataType_IsValid(type)
             ? onnx::TensorProto::DataType_Name(static_cast<onnx::TensorProto::DataType>(type))
             : std::to_string(type);
}

// A tensor's float values: raw_data, float_data or an external data file
// (relative to `model_dir`, inside it).
Tensor DecodeTensor(const onnx::TensorProto& t, const std::string& what, const std::string& path,
                    const fs::path& model_dir) {
  if (t.data_type() != onnx::TensorProto::FLOAT) {
    ThrowError("{}: {}: data_type {}: heft reads FLOAT tensors only", path, what, TypeName(t.data_type()));
  }
  Tensor out;
  out.dims.assign(t.dims().begin(), t.dims().end());
  for (int64_t d : out.dims) {
    if (d < 0) ThrowError("{}: {}: dims {}: negative dimension", path, what, DimsString(out.dims));
  }
  const int64_t n = out.numel();
  std::string bytes;
  bool raw = false;
  if (t.data_location() == onnx::TensorProto::EXTERNAL) {
    std::string location;
    int64_t offset = 0, length = -1;
    for (const auto& e : t.external_data()) {
      if (e.key() == "location") {
        location = e.value();
      } else if (e.key() == "offset" || e.key() == "length") {
        char* end = nullptr;
        const long long v = std::strtoll(e.value().c_str(), &end, 10);
        if (e.value().empty() || *end != '\0' || v < 0) {
          ThrowError("{}: {}: external_data {}: '{}': expected a non-negative integer", path, what, e.key(), e.value());
        }
        (e.key() == "offset" ? offset : length) = v;
      }
    }
    const fs::path rel(location);
    if (location.empty() || rel.is_absolute() ||
        std::any_of(rel.begin(), rel.end(), [](const fs::path& p) { return p == ".."; })) {
      ThrowError("{}: {}: external_data location '{}': expected a file name relative to the model's directory", path,
                 what, location);
    }
    const std::string data_path = (model_dir / rel).string();
    std::ifstream in(data_path, std::ios::binary);
    if (!in) ThrowError("{}: {}: external data file {} cannot be opened", path, what, data_path);
    in.seekg(0, std::ios::end);
    const int64_t size = static_cast<int64_t>(in.tellg());
    if (length < 0) length = size - offset;
    if (length != n * 4) {
      ThrowError("{}: {}: external_data length {} bytes, but dims {} need {}", path, what, length,
                 DimsString(out.dims), n * 4);
    }
    if (offset + length > size) {
      ThrowError("{}: {}: external data {} holds {} bytes, the tensor needs bytes {} to {}", path, what, data_path,
                 size, offset, offset + length);
    }
    bytes.resize(static_cast<size_t>(length));
    in.seekg(offset);
    in.read(bytes.data(), length);
    if (!in) ThrowError("{}: {}: reading external data {} failed", path, what, data_path);
    raw = true;
  } else if (t.has_raw_data()) {
    bytes = t.raw_data();
    if (static_cast<int64_t>(bytes.size()) != n * 4) {
      ThrowError("{}: {}: raw_data holds {} bytes, dims {} need {}", path, what, bytes.size(), DimsString(out.dims),
                 n * 4);
    }
    raw = true;
  }
  if (raw) {
    out.values.resize(static_cast<size_t>(n));
    std::memcpy(out.values.data(), bytes.data(), bytes.size());  // little endian, as x86-64 and ARM64
  } else {
    if (t.float_data_size() != n) {
      ThrowError("{}: {}: float_data holds {} values, dims {} need {}", path, what, t.float_data_size(),
                 DimsString(out.dims), n);
    }
    out.values.assign(t.float_data().begin(), t.float_data().end());
  }
  for (size_t i = 0; i < out.values.size(); ++i) {
    if (!std::isfinite(out.values[i])) ThrowError("{}: {}: value {} is not finite", path, what, i);
  }
  return out;
}

// The symbolic value of a graph edge while the graph is matched.
struct Value {
  enum Kind { kConstant, kInput, kNormalized, kMlp, kConcat };
  Kind kind = kConstant;
  Tensor constant;
  // kNormalized: which normalizer steps have run (in order Sub, Div, Clip).
  int norm_stage = 0;
  // kMlp: the layers so far; `from_concat` if its first layer read the
  // Concat(n, latent), else n; `activated` after an Elu on its last layer;
  // `pending_matmul` after a MatMul whose Add (bias) has not come yet.
  std::vector<OnnxMlpPolicy::Layer> layers;
  bool from_concat = false;
  bool activated = false;
  bool pending_matmul = false;
  // kConcat: the latent MLP (its layers).
  std::vector<OnnxMlpPolicy::Layer> latent;
};

class GraphMatcher {
 public:
  GraphMatcher(const std::string& path, const fs::path& dir) : path_(path), dir_(dir) {}

  OnnxMlpPolicy Match(const onnx::GraphProto& g, OnnxMlpPolicy policy) {
    // The actions: the output named "actions" (peers' exports also output
    // the motion's reference at a time_step input), else the only output.
    const onnx::ValueInfoProto* output = nullptr;
    std::string outputs;
    for (const auto& o : g.output()) {
      outputs += (outputs.empty() ? "" : ", ") + o.name();
      if (o.name() == "actions") output = &o;
    }
    if (output == nullptr && g.output_size() == 1) output = &g.output(0);
    if (output == nullptr) {
      ThrowError("{}: graph outputs {}: none is named 'actions' (heft reads the policy's actions output)", path_,
                 outputs.empty() ? "(none)" : outputs);
    }
    // Only the nodes the actions depend on are read (a peer's export also
    // indexes an embedded motion by time_step: other ops, other inputs).
    std::map<std::string, int> producer;
    for (int k = 0; k < g.node_size(); ++k) {
      for (const auto& o : g.node(k).output()) producer[o] = k;
    }
    std::vector<bool> needed(g.node_size(), false);
    std::set<std::string> read;  // every value a needed node reads
    std::vector<std::string> stack = {output->name()};
    while (!stack.empty()) {
      const std::string v = stack.back();
      stack.pop_back();
      if (!read.insert(v).second) continue;
      const auto it = producer.find(v);
      if (it == producer.end() || needed[it->second]) continue;
      needed[it->second] = true;
      for (const auto& in : g.node(it->second).input()) {
        if (!in.empty()) stack.push_back(in);
      }
    }
    std::set<std::string> initializers;
    for (const auto& t : g.initializer()) {
      initializers.insert(t.name());
      if (!read.count(t.name())) continue;
      Value v;
      v.constant = DecodeTensor(t, fmt::format("initializer '{}'", t.name()), path_, dir_);
      values_[t.name()] = std::move(v);
    }
    // The observation: the graph input (not an initializer; IR < 4 lists
    // those as inputs too) the actions read.
    std::vector<const onnx::ValueInfoProto*> inputs;
    std::string input_names;
    for (const auto& in : g.input()) {
      if (initializers.count(in.name()) || !read.count(in.name())) continue;
      inputs.push_back(&in);
      input_names += (input_names.empty() ? "'" : ", '") + in.name() + "'";
    }
    if (inputs.size() != 1) {
      ThrowError("{}: the actions '{}' read {} graph inputs ({}); heft reads policies whose actions depend on one "
                 "(the observation)",
                 path_, output->name(), inputs.size(), inputs.empty() ? "none" : input_names);
    }
    policy.input_name = inputs[0]->name();
    policy.output_name = output->name();
    obs_dim_ = FeatureDim(*inputs[0], "input");
    const int out_dim = FeatureDim(*output, "output");
    policy.mean.assign(obs_dim_, 0.0f);
    policy.divisor.assign(obs_dim_, 1.0f);
    Value input;
    input.kind = Value::kInput;
    values_[policy.input_name] = input;
    for (int k = 0; k < g.node_size(); ++k) {
      if (needed[k]) Apply(g.node(k));
    }
    // The normalizer's steps up to the one the network reads (a step after
    // it, on a branch nothing reads, does not count).
    if (read_stage_ >= 1 && mean_) policy.mean = *mean_;
    if (read_stage_ >= 2 && divisor_) policy.divisor = *divisor_;
    if (read_stage_ >= 3 && clip_) policy.clip = *clip_;
    const auto it = values_.find(policy.output_name);
    if (it == values_.end()) ThrowError("{}: graph output '{}' is not computed by any node", path_, policy.output_name);
    const Value& out = it->second;
    if (out.kind != Value::kMlp || out.pending_matmul) {
      ThrowError("{}: graph output '{}' is not the output of a Gemm (or MatMul + Add) layer", path_,
                 policy.output_name);
    }
    if (out.activated) ThrowError("{}: graph output '{}': an Elu after the last layer is not supported", path_,
                                  policy.output_name);
    policy.actor = out.layers;
    if (out.from_concat) policy.adapter = out.latent;
    if (policy.action_dim() != out_dim && out_dim > 0) {
      ThrowError("{}: graph output '{}' declares {} values, its last layer gives {}", path_, policy.output_name,
                 out_dim, policy.action_dim());
    }
    return policy;
  }

 private:
  // The last dimension of a [1, N], [N] or [batch, N] float tensor (0 if
  // the shape is absent or symbolic).
  int FeatureDim(const onnx::ValueInfoProto& v, const char* what) {
    if (!v.type().has_tensor_type()) ThrowError("{}: graph {} '{}' is not a tensor", path_, what, v.name());
    const auto& tt = v.type().tensor_type();
    if (tt.elem_type() != onnx::TensorProto::FLOAT) {
      ThrowError("{}: graph {} '{}': elem_type {}: expected FLOAT", path_, what, v.name(), TypeName(tt.elem_type()));
    }
    const auto& dims = tt.shape().dim();
    if (dims.empty() || dims.size() > 2) {
      ThrowError("{}: graph {} '{}': {} dimensions; expected [1, N] or [N]", path_, what, v.name(), dims.size());
    }
    if (dims.size() == 2 && dims[0].has_dim_value() && dims[0].dim_value() != 1) {
      ThrowError("{}: graph {} '{}': batch dimension {}; heft runs policies at batch 1", path_, what, v.name(),
                 dims[0].dim_value());
    }
    const auto& last = dims[dims.size() - 1];
    if (!last.has_dim_value() || last.dim_value() <= 0) {
      if (std::string(what) == "input") {
        ThrowError("{}: graph input '{}': its feature dimension is not a fixed size", path_, v.name());
      }
      return 0;
    }
    return static_cast<int>(last.dim_value());
  }

  std::string NodeName(const onnx::NodeProto& n) const {
    return fmt::format("node '{}' ({})", n.name().empty() ? (n.output_size() ? n.output(0) : "?") : n.name(),
                       n.op_type());
  }

  Value& In(const onnx::NodeProto& n, int k) {
    if (k >= n.input_size() || n.input(k).empty()) ThrowError("{}: {}: input {} is missing", path_, NodeName(n), k);
    const auto it = values_.find(n.input(k));
    if (it == values_.end()) {
      ThrowError("{}: {}: input '{}' is not computed before it (graph not in topological order, or unknown)", path_,
                 NodeName(n), n.input(k));
    }
    return it->second;
  }

  const Tensor& Const(const onnx::NodeProto& n, int k) {
    const Value& v = In(n, k);
    if (v.kind != Value::kConstant) {
      ThrowError("{}: {}: input '{}' must be a constant (an initializer or a Constant node)", path_, NodeName(n),
                 n.input(k));
    }
    return v.constant;
  }

  const onnx::AttributeProto* Attr(const onnx::NodeProto& n, const std::string& name) {
    for (const auto& a : n.attribute()) {
      if (a.name() == name) return &a;
    }
    return nullptr;
  }

  void CheckAttrs(const onnx::NodeProto& n, std::initializer_list<const char*> known) {
    for (const auto& a : n.attribute()) {
      if (std::none_of(known.begin(), known.end(), [&](const char* k) { return a.name() == k; })) {
        ThrowError("{}: {}: attribute '{}' is not supported", path_, NodeName(n), a.name());
      }
    }
  }

  // A per-feature constant of the observation: [N] or [1, N] (or a scalar).
  std::vector<float> FeatureVector(const onnx::NodeProto& n, int k) {
    const Tensor& t = Const(n, k);
    const bool scalar = t.numel() == 1;
    const bool vector = (t.dims.size() == 1 && t.dims[0] == obs_dim_) ||
                        (t.dims.size() == 2 && t.dims[0] == 1 && t.dims[1] == obs_dim_);
    if (!scalar && !vector) {
      ThrowError("{}: {}: constant '{}' has dims {}; expected [{}] or [1, {}] (one value per observation)", path_,
                 NodeName(n), n.input(k), DimsString(t.dims), obs_dim_, obs_dim_);
    }
    return scalar ? std::vector<float>(obs_dim_, t.values[0]) : t.values;
  }

  // The normalized observation a first layer reads: the input itself, or
  // after some of the normalizer's steps.
  static bool IsObservation(const Value& v) { return v.kind == Value::kInput || v.kind == Value::kNormalized; }

  void Define(const onnx::NodeProto& n, Value v) {
    if (n.output_size() != 1) ThrowError("{}: {}: {} outputs; heft reads nodes with one", path_, NodeName(n),
                                         n.output_size());
    values_[n.output(0)] = std::move(v);
  }

  Value Normalized(const onnx::NodeProto& n, const Value& x, int stage) {
    if (!IsObservation(x)) ThrowError("{}: {}: only the observation's normalizer may use {}", path_, NodeName(n),
                                      n.op_type());
    if (normalizer_node_ && x.kind == Value::kInput) {
      ThrowError("{}: {}: a second normalizer on the observation (the first was {})", path_, NodeName(n),
                 *normalizer_node_);
    }
    if (x.norm_stage >= stage) {
      ThrowError("{}: {}: the normalizer's steps must come in the order Sub, Div, Clip, each once", path_,
                 NodeName(n));
    }
    if (!normalizer_node_) normalizer_node_ = NodeName(n);
    Value v;
    v.kind = Value::kNormalized;
    v.norm_stage = stage;
    return v;
  }

  OnnxMlpPolicy::Layer MakeLayer(const onnx::NodeProto& n, const Tensor& w, bool transposed, int in_dim) {
    if (w.dims.size() != 2) ThrowError("{}: {}: weight '{}' has dims {}; expected a matrix", path_, NodeName(n),
                                       n.input(1), DimsString(w.dims));
    OnnxMlpPolicy::Layer l;
    // transposed: [out, in] (Gemm transB = 1, torch's Linear); else [in, out].
    l.out = static_cast<int>(transposed ? w.dims[0] : w.dims[1]);
    l.in = static_cast<int>(transposed ? w.dims[1] : w.dims[0]);
    if (l.in != in_dim) {
      ThrowError("{}: {}: weight '{}' takes {} inputs, the layer's input gives {}", path_, NodeName(n), n.input(1),
                 l.in, in_dim);
    }
    l.weight.resize(static_cast<size_t>(l.out) * l.in);
    for (int o = 0; o < l.out; ++o) {
      for (int i = 0; i < l.in; ++i) {
        l.weight[static_cast<size_t>(o) * l.in + i] =
            transposed ? w.values[static_cast<size_t>(o) * l.in + i] : w.values[static_cast<size_t>(i) * l.out + o];
      }
    }
    l.bias.assign(l.out, 0.0f);
    return l;
  }

  void SetBias(const onnx::NodeProto& n, int k, OnnxMlpPolicy::Layer* l) {
    const Tensor& b = Const(n, k);
    const bool ok = b.numel() == l->out && (b.dims.size() == 1 || (b.dims.size() == 2 && b.dims[0] == 1));
    if (!ok) ThrowError("{}: {}: bias '{}' has dims {}; expected [{}]", path_, NodeName(n), n.input(k),
                        DimsString(b.dims), l->out);
    l->bias = b.values;
  }

  // Every reader of the observation must read it after the same normalizer
  // step (the adapter and the actor share one normalizer).
  void ReadObservation(const onnx::NodeProto& n, const Value& x) {
    if (read_stage_ >= 0 && read_stage_ != x.norm_stage) {
      ThrowError("{}: {}: reads the observation at another normalizer step than an earlier layer", path_,
                 NodeName(n));
    }
    read_stage_ = x.norm_stage;
  }

  // The input width of a layer reading `x`, and the new MLP value it starts
  // or continues.
  Value LayerInput(const onnx::NodeProto& n, const Value& x, int* in_dim) {
    Value v;
    v.kind = Value::kMlp;
    if (IsObservation(x)) {
      ReadObservation(n, x);
      *in_dim = obs_dim_;
    } else if (x.kind == Value::kConcat) {
      v.from_concat = true;
      v.latent = x.latent;
      *in_dim = obs_dim_ + x.latent.back().out;
    } else if (x.kind == Value::kMlp && x.activated && !x.pending_matmul) {
      v = x;
      v.activated = false;
      *in_dim = x.layers.back().out;
    } else if (x.kind == Value::kMlp) {
      ThrowError("{}: {}: two layers without an Elu between them are not supported", path_, NodeName(n));
    } else {
      ThrowError("{}: {}: its input '{}' is a constant", path_, NodeName(n), n.input(0));
    }
    return v;
  }

  void Apply(const onnx::NodeProto& n) {
    if (!n.domain().empty() && n.domain() != "ai.onnx") {
      ThrowError("{}: {}: domain '{}': heft reads the default ONNX operator set only", path_, NodeName(n), n.domain());
    }
    const std::string& op = n.op_type();
    if (op == "Constant") {
      CheckAttrs(n, {"value", "value_float", "value_floats"});
      Value v;
      if (const auto* a = Attr(n, "value"); a && a->has_t()) {
        v.constant = DecodeTensor(a->t(), NodeName(n) + " value", path_, dir_);
      } else if (const auto* f = Attr(n, "value_float")) {
        v.constant.values = {f->f()};
      } else if (const auto* fs = Attr(n, "value_floats")) {
        v.constant.dims = {fs->floats_size()};
        v.constant.values.assign(fs->floats().begin(), fs->floats().end());
      } else {
        ThrowError("{}: {}: a Constant needs 'value', 'value_float' or 'value_floats'", path_, NodeName(n));
      }
      Define(n, std::move(v));
    } else if (op == "Identity") {
      CheckAttrs(n, {});
      Define(n, In(n, 0));
    } else if (op == "Sub") {
      CheckAttrs(n, {});
      Value v = Normalized(n, In(n, 0), 1);
      mean_ = FeatureVector(n, 1);
      Define(n, v);
    } else if (op == "Div") {
      CheckAttrs(n, {});
      Value v = Normalized(n, In(n, 0), 2);
      divisor_ = FeatureVector(n, 1);
      for (float d : *divisor_) {
        if (!(d > 0)) ThrowError("{}: {}: divisor '{}' holds {}; expected positive values", path_, NodeName(n),
                                 n.input(1), d);
      }
      Define(n, v);
    } else if (op == "Clip") {
      CheckAttrs(n, {});
      Value v = Normalized(n, In(n, 0), 3);
      auto bound = [&](int k) -> std::optional<float> {
        if (k >= n.input_size() || n.input(k).empty()) return std::nullopt;
        const Tensor& t = Const(n, k);
        if (t.numel() != 1) ThrowError("{}: {}: bound '{}' is not a scalar", path_, NodeName(n), n.input(k));
        return t.values[0];
      };
      const auto lo = bound(1), hi = bound(2);
      if (!lo || !hi || *lo != -*hi || !(*hi > 0)) {
        ThrowError("{}: {}: the observation clip must be symmetric, [-c, c] with c > 0 (got [{}, {}])", path_,
                   NodeName(n), lo ? fmt::format("{}", *lo) : "none", hi ? fmt::format("{}", *hi) : "none");
      }
      clip_ = *hi;
      Define(n, v);
    } else if (op == "Gemm") {
      CheckAttrs(n, {"alpha", "beta", "transA", "transB"});
      auto attr_f = [&](const char* name, float def) {
        const auto* a = Attr(n, name);
        return a ? a->f() : def;
      };
      auto attr_i = [&](const char* name, int64_t def) {
        const auto* a = Attr(n, name);
        return a ? a->i() : def;
      };
      if (attr_f("alpha", 1) != 1 || attr_f("beta", 1) != 1 || attr_i("transA", 0) != 0) {
        ThrowError("{}: {}: alpha {}, beta {}, transA {}: heft reads Gemm with alpha 1, beta 1, transA 0", path_,
                   NodeName(n), attr_f("alpha", 1), attr_f("beta", 1), attr_i("transA", 0));
      }
      int in_dim = 0;
      Value v = LayerInput(n, In(n, 0), &in_dim);
      OnnxMlpPolicy::Layer l = MakeLayer(n, Const(n, 1), attr_i("transB", 0) != 0, in_dim);
      if (n.input_size() > 2 && !n.input(2).empty()) SetBias(n, 2, &l);
      v.layers.push_back(std::move(l));
      Define(n, std::move(v));
    } else if (op == "MatMul") {
      CheckAttrs(n, {});
      int in_dim = 0;
      Value v = LayerInput(n, In(n, 0), &in_dim);
      v.layers.push_back(MakeLayer(n, Const(n, 1), /*transposed=*/false, in_dim));
      v.pending_matmul = true;
      Define(n, std::move(v));
    } else if (op == "Add") {
      CheckAttrs(n, {});
      // Either order: Add(MatMul, bias) or Add(bias, MatMul).
      const int layer = In(n, 0).kind == Value::kMlp ? 0 : 1;
      Value x = In(n, layer);
      if (x.kind != Value::kMlp || !x.pending_matmul) {
        ThrowError("{}: {}: heft reads Add only as a MatMul's bias", path_, NodeName(n));
      }
      SetBias(n, 1 - layer, &x.layers.back());
      x.pending_matmul = false;
      Define(n, std::move(x));
    } else if (op == "Elu") {
      CheckAttrs(n, {"alpha"});
      const auto* a = Attr(n, "alpha");
      if (a && a->f() != 1.0f) ThrowError("{}: {}: alpha {}: heft's ELU has alpha 1", path_, NodeName(n), a->f());
      Value x = In(n, 0);
      if (x.kind != Value::kMlp || x.activated || x.pending_matmul) {
        ThrowError("{}: {}: an Elu must follow a Gemm (or MatMul + Add) layer", path_, NodeName(n));
      }
      x.activated = true;
      Define(n, std::move(x));
    } else if (op == "Concat") {
      CheckAttrs(n, {"axis"});
      const auto* a = Attr(n, "axis");
      const int64_t axis = a ? a->i() : 0;
      if (axis != 1 && axis != -1) ThrowError("{}: {}: axis {}: heft reads a Concat of features (axis 1)", path_,
                                              NodeName(n), axis);
      if (n.input_size() != 2 || !IsObservation(In(n, 0)) || In(n, 1).kind != Value::kMlp || In(n, 1).activated ||
          In(n, 1).pending_matmul || In(n, 1).from_concat) {
        ThrowError("{}: {}: heft reads one Concat, of the normalized observation and an MLP's output (the latent)",
                   path_, NodeName(n));
      }
      ReadObservation(n, In(n, 0));
      Value v;
      v.kind = Value::kConcat;
      v.latent = In(n, 1).layers;
      Define(n, std::move(v));
    } else {
      ThrowError("{}: {}: op '{}' is not supported (heft reads Sub, Div, Clip, Gemm, MatMul, Add, Elu, Concat, "
                 "Identity and Constant)",
                 path_, NodeName(n), op);
    }
  }

  std::string path_;
  fs::path dir_;
  int obs_dim_ = 0;
  std::optional<std::string> normalizer_node_;
  std::optional<std::vector<float>> mean_, divisor_;
  std::optional<double> clip_;
  // The normalizer stage the network's layers read (-1: none yet).
  int read_stage_ = -1;
  std::map<std::string, Value> values_;
};

}  // namespace

bool IsOnnxPath(const std::string& path) { return fs::path(path).extension() == ".onnx"; }

namespace {

// The model proto, checked against a shipped manifest if one lists it.
onnx::ModelProto ReadModel(const std::string& path) {
  const std::string bytes = ReadFileBytes(path);
  CheckShippedFile(path, bytes);
  onnx::ModelProto model;
  if (!model.ParseFromString(bytes)) ThrowError("{}: not an ONNX model (the protobuf does not parse)", path);
  if (!model.has_graph()) ThrowError("{}: field graph: missing", path);
  return model;
}

}  // namespace

bool IsHeftOnnxExport(const std::string& path) {
  const onnx::ModelProto model = ReadModel(path);
  return std::any_of(model.metadata_props().begin(), model.metadata_props().end(),
                     [](const onnx::StringStringEntryProto& e) { return e.key() == kManifestKey; });
}

OnnxMlpPolicy ReadOnnxPolicy(const std::string& path) {
  const onnx::ModelProto model = ReadModel(path);
  OnnxMlpPolicy policy;
  policy.ir_version = model.ir_version();
  policy.producer = model.producer_name();
  for (const auto& o : model.opset_import()) {
    if (o.domain().empty() || o.domain() == "ai.onnx") policy.opset = o.version();
  }
  if (policy.opset < kMinOpset || policy.opset > kMaxOpset) {
    ThrowError("{}: field opset_import: default-domain opset {}: heft reads opsets {} to {}", path,
               policy.opset == 0 ? std::string("absent") : std::to_string(policy.opset), kMinOpset, kMaxOpset);
  }
  for (const auto& m : model.metadata_props()) policy.metadata[m.key()] = m.value();
  const auto manifest = policy.metadata.find(kManifestKey);
  if (manifest != policy.metadata.end()) {
    ParseTextProto(manifest->second, path + " metadata_props '" + kManifestKey + "'", &policy.manifest);
    policy.has_heft_manifest = true;
  }
  const fs::path dir = fs::path(path).parent_path();
  return GraphMatcher(path, dir.empty() ? fs::path(".") : dir).Match(model.graph(), std::move(policy));
}

OnnxMlpPolicy OnnxPolicyFromCheckpoint(const Checkpoint& c, const std::string& source) {
  OnnxMlpPolicy p;
  if (c.manifest.deploy_weights() != config::FLOAT32) {
    ThrowError("{}: deploy_weights {}: its weights were rounded at an export; an ONNX export starts from float32 "
               "weights (export the training checkpoint)",
               source, config::TensorEncoding_Name(c.manifest.deploy_weights()));
  }
  auto mlp = [&](const std::string& prefix) {
    std::vector<OnnxMlpPolicy::Layer> layers;
    for (int index = 0;; index += 2) {
      const std::string w = prefix + std::to_string(index) + ".weight";
      if (!c.tensors.count(w)) break;
      const HostTensor& wt = c.Get(w, source);
      if (wt.shape.size() != 2) ThrowError("{}: tensor '{}' is not a matrix", source, w);
      OnnxMlpPolicy::Layer l;
      l.out = static_cast<int>(wt.shape[0]);
      l.in = static_cast<int>(wt.shape[1]);
      l.weight = wt.data;
      l.bias = c.Get(prefix + std::to_string(index) + ".bias", source, {wt.shape[0]}).data;
      layers.push_back(std::move(l));
    }
    return layers;
  };
  p.actor = mlp("student_actor.");
  p.adapter = mlp("adapter.");
  if (p.actor.empty()) ThrowError("{}: no 'student_actor.0.weight' tensor (not a deployable checkpoint?)", source);
  const int obs = p.adapter.empty() ? p.actor.front().in : p.adapter.front().in;
  p.mean = c.Get("student_norm.mean", source, {obs}).data;
  const auto& var = c.Get("student_norm.var", source, {obs}).data;
  p.divisor.resize(obs);
  // DeployablePolicy's normalizer: (x - mu) / (sqrt(var) + 0.01).
  for (int i = 0; i < obs; ++i) p.divisor[i] = std::sqrt(var[i]) + 0.01f;
  p.clip = c.manifest.config().network().observation_clip();
  p.manifest = c.manifest;
  p.has_heft_manifest = true;
  return p;
}

void WriteOnnxPolicy(const std::string& path, const OnnxMlpPolicy& p, bool external_data) {
  if (p.actor.empty()) ThrowError("{}: the policy has no actor layers", path);
  onnx::ModelProto m;
  m.set_ir_version(kWriteIrVersion);
  m.set_producer_name("heft");
  auto* opset = m.add_opset_import();
  opset->set_domain("");
  opset->set_version(kWriteOpset);
  std::map<std::string, std::string> meta = p.metadata;
  if (p.has_heft_manifest) meta[kManifestKey] = TextProtoString(p.manifest);
  for (const auto& [k, v] : meta) {
    auto* e = m.add_metadata_props();
    e->set_key(k);
    e->set_value(v);
  }
  onnx::GraphProto* g = m.mutable_graph();
  g->set_name(p.adapter.empty() ? "heft_policy" : "heft_student_adapter");
  const int obs = p.observation_dim();
  auto value_info = [](onnx::ValueInfoProto* v, const std::string& name, int dim) {
    v->set_name(name);
    auto* tt = v->mutable_type()->mutable_tensor_type();
    tt->set_elem_type(onnx::TensorProto::FLOAT);
    tt->mutable_shape()->add_dim()->set_dim_value(1);
    tt->mutable_shape()->add_dim()->set_dim_value(dim);
  };
  value_info(g->add_input(), "obs", obs);
  value_info(g->add_output(), "actions", p.action_dim());

  std::string data;  // the external data file's bytes
  const std::string data_name = fs::path(path).filename().string() + ".data";
  auto initializer = [&](const std::string& name, std::vector<int64_t> dims, const std::vector<float>& values) {
    auto* t = g->add_initializer();
    t->set_name(name);
    t->set_data_type(onnx::TensorProto::FLOAT);
    for (int64_t d : dims) t->add_dims(d);
    const size_t bytes = values.size() * sizeof(float);
    if (external_data && bytes >= kOnnxExternalBytes) {
      t->set_data_location(onnx::TensorProto::EXTERNAL);
      auto entry = [&](const char* k, const std::string& v) {
        auto* e = t->add_external_data();
        e->set_key(k);
        e->set_value(v);
      };
      entry("location", data_name);
      entry("offset", std::to_string(data.size()));
      entry("length", std::to_string(bytes));
      data.append(reinterpret_cast<const char*>(values.data()), bytes);
    } else {
      t->set_raw_data(std::string(reinterpret_cast<const char*>(values.data()), bytes));
    }
  };
  auto node = [&](const std::string& op, std::vector<std::string> in, const std::string& out) {
    auto* n = g->add_node();
    n->set_op_type(op);
    n->set_name(out);
    for (const auto& i : in) n->add_input(i);
    n->add_output(out);
    return n;
  };
  initializer("obs_mean", {1, obs}, p.mean);
  initializer("obs_divisor", {1, obs}, p.divisor);
  node("Sub", {"obs", "obs_mean"}, "obs_centered");
  std::string normalized = "obs_scaled";
  node("Div", {"obs_centered", "obs_divisor"}, normalized);
  if (std::isfinite(p.clip)) {
    initializer("obs_clip_min", {}, {static_cast<float>(-p.clip)});
    initializer("obs_clip_max", {}, {static_cast<float>(p.clip)});
    node("Clip", {normalized, "obs_clip_min", "obs_clip_max"}, "obs_normalized");
    normalized = "obs_normalized";
  }
  // torch Sequential names: Linear at even indices, ELU between.
  auto mlp = [&](const std::string& prefix, const std::vector<OnnxMlpPolicy::Layer>& layers, std::string x,
                 const std::string& out) {
    for (size_t k = 0; k < layers.size(); ++k) {
      const auto& l = layers[k];
      const std::string base = prefix + std::to_string(2 * k);
      initializer(base + ".weight", {l.out, l.in}, l.weight);
      initializer(base + ".bias", {l.out}, l.bias);
      const bool last = k + 1 == layers.size();
      auto* gemm = node("Gemm", {x, base + ".weight", base + ".bias"}, last ? out : base);
      auto* t = gemm->add_attribute();
      t->set_name("transB");
      t->set_type(onnx::AttributeProto::INT);
      t->set_i(1);
      x = last ? out : base;
      if (!last) {
        node("Elu", {x}, prefix + std::to_string(2 * k + 1));
        x = prefix + std::to_string(2 * k + 1);
      }
    }
  };
  std::string actor_in = normalized;
  if (!p.adapter.empty()) {
    mlp("adapter.", p.adapter, normalized, "latent");
    auto* concat = node("Concat", {normalized, "latent"}, "actor_input");
    auto* axis = concat->add_attribute();
    axis->set_name("axis");
    axis->set_type(onnx::AttributeProto::INT);
    axis->set_i(1);
    actor_in = "actor_input";
  }
  mlp("student_actor.", p.actor, actor_in, "actions");

  std::string model_bytes;
  if (!m.SerializeToString(&model_bytes)) ThrowError("{}: the ONNX model does not serialize", path);
  // The data first: a reader that finds the new model finds its data.
  const std::string data_path = path + ".data";
  if (!data.empty()) {
    WriteFileAtomically(data_path, data);
  } else if (fs::exists(data_path)) {
    fs::remove(data_path);
  }
  WriteFileAtomically(path, model_bytes);
}

}  // namespace heft
