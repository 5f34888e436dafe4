// labeler: the WPC labeler farm (heft/labeler, heft/wpc).
//   labeler coordinator [--db labeler.db] [--lease 30] [--max-attempts 3]
//   labeler worker [--id ID] [--threads N]
//   labeler submit --motions LIB --expert CKPT|builtin:hold --robot g1|l7 [--window 5 --grid 30:0:5 --ramp 1 --method linear --request-id KEY]
//   labeler status [JOB] | results JOB --out caps.pb | cancel JOB | plot JOB --motion NAME --out trace.svg [--progress 1 --train-config ENV]
// All roles meet on one DDS domain (--domain, default 20), pinned by
// --dds-config (default configs/dds/loopback.xml) unless CYCLONEDDS_URI is set.
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <string>

#include <CLI/CLI.hpp>

#include "heft/cluster/hub_watch.h"
#include "heft/cluster/service_identity.h"
#include "heft/cluster/stop_signal.h"
#include "heft/common/error.h"
#include "heft/common/paths.h"
#include "heft/labeler/coordinator.h"
#include "heft/labeler/farm_client.h"
#include "heft/labeler/farm_worker.h"
#include "heft/transport/dds_bus.h"
#include "heft/transport/health_file.h"
#include "heft/wpc/caps_file.h"

namespace {

namespace fs = std::filesystem;
using namespace heft;

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"heft labeler: the WPC payload-cap labeler farm (Algorithm 1)"};
  app.require_subcommand(1);
  int domain = 20;
  std::string dds_config = SourcePath("configs/dds/loopback.xml");
  app.add_option("--domain", domain, "DDS domain of the farm")->capture_default_str();
  app.add_option("--dds-config", dds_config, "Cyclone DDS XML (unless CYCLONEDDS_URI is set)")->capture_default_str();
  double timeout = 10;
  app.add_option("--timeout", timeout, "Seconds to wait for the coordinator")->capture_default_str();

  std::string db = "labeler.db";
  double lease_s = 30;
  auto* coord = app.add_subcommand("coordinator", "Run the coordinator (SQLite job store)");
  coord->add_option("--db", db, "SQLite job store")->capture_default_str();
  coord->add_option("--lease", lease_s, "Lease time-out (s)")->capture_default_str();
  int max_attempts = 3;
  coord->add_option("--max-attempts", max_attempts, "Leases of a task (errors and expiries) before it fails")
      ->capture_default_str();
  std::string worker_id;
  int threads = 1;
  int tasks_per_lease = labeler::FarmWorkerOptions().tasks_per_lease;
  auto* worker = app.add_subcommand("worker", "Run a worker");
  worker->add_option("--id", worker_id, "Worker id (default labeler-<host>-<pid>)");
  worker->add_option("--threads", threads, "Env threads")->capture_default_str();
  worker->add_option("--tasks-per-lease", tasks_per_lease, "Windows asked for per lease request (1-16)")
      ->capture_default_str()
      ->check(CLI::Range(1, 16));
  double hub_lost_exit_s = 0;
  worker->add_option("--hub-lost-exit-s", hub_lost_exit_s,
                     "Exit 75 once no coordinator has been matched this long (0: never), so that a restart "
                     "resolves its name again")
      ->capture_default_str()
      ->check([](const std::string& v) {
        try {
          size_t used = 0;
          const double s = std::stod(v, &used);
          if (used == v.size() && s >= 0) return std::string();
        } catch (const std::exception&) {
        }
        return "value '" + v + "': expected seconds >= 0 (0: never exit)";
      });
  std::string motions, expert, robot = "g1", grid = "30:0:5", method = "linear";
  double window = 5, ramp = 1;
  std::string submit_key;
  auto* submit = app.add_subcommand("submit", "Submit a labeling job; prints its id");
  submit->add_option("--request-id", submit_key,
                     "Idempotency key (default: random): a submit with a key that already made a job prints that "
                     "job's id and makes no new one");
  submit->add_option("--motions", motions, "Motion library")->required();
  submit->add_option("--expert", expert, "Expert checkpoint (or builtin:hold, builtin:reference)")->required();
  submit->add_option("--robot", robot, "g1 or l7")->capture_default_str();
  submit->add_option("--window", window, "Window length (s)")->capture_default_str();
  submit->add_option("--grid", grid, "Load grid high:low:step (kg)")->capture_default_str();
  submit->add_option("--ramp", ramp, "Ramp before each window (s)")->capture_default_str();
  submit->add_option("--method", method, "linear (Algorithm 1) or bisection")->capture_default_str();
  std::string job, out, motion_name;
  auto* status = app.add_subcommand("status", "Progress of one job or all");
  status->add_option("job", job, "Job id");
  auto* results = app.add_subcommand("results", "Write a finished job's caps file");
  results->add_option("job", job, "Job id")->required();
  results->add_option("--out", out, "Caps file (binary PayloadCapsFile)")->required();
  auto* cancel = app.add_subcommand("cancel", "Cancel a job (its results are kept)");
  cancel->add_option("job", job, "Job id")->required();
  auto* plot = app.add_subcommand("plot", "Cap per window with sampled training loads, as SVG");
  plot->add_option("job", job, "Job id")->required();
  plot->add_option("--motion", motion_name, "Motion name")->required();
  plot->add_option("--out", out, "Output .svg")->required();
  labeler::TracePlotOptions plot_options;
  plot->add_option("--progress", plot_options.progress, "WPC training progress p of the sampled loads")
      ->capture_default_str();
  plot->add_option("--train-config", plot_options.training_env,
                   "Env config the loads are sampled in (default: the expert's training env)");
  CLI11_PARSE(app, argc, argv);

  const auto& stop = cluster::InstallStopSignals();
  try {
    transport::EnsureDdsConfig(dds_config);
    // HEFT_HEALTH_FILE (compose health checks): touched on every heartbeat.
    auto bus = transport::WithHealthFileFromEnv(transport::MakeDdsBus(domain));
    if (coord->parsed()) {
      labeler::CoordinatorConfig c;
      c.set_db(db);
      c.set_lease_s(lease_s);
      c.set_max_attempts(max_attempts);
      labeler::Coordinator coordinator(*bus, c, "labeler-coordinator");
      coordinator.Run(stop);
      return 0;
    }
    if (worker->parsed()) {
      labeler::FarmWorkerOptions o;
      o.num_threads = threads;
      o.tasks_per_lease = tasks_per_lease;
      o.hub_lost_exit_s = hub_lost_exit_s;
      labeler::FarmWorker w(*bus, worker_id.empty() ? cluster::DefaultServiceId("labeler") : worker_id, o);
      w.Run(stop);
      return 0;
    }
    labeler::FarmClient client(*bus, cluster::DefaultServiceId("labeler-cli"));
    labeler::ControlRequest req;
    if (submit->parsed()) {
      req.set_op(labeler::ControlRequest::SUBMIT);
      // Checked first: a bad key costs no library or checkpoint reads.
      if (submit->count("--request-id") > 0) {
        labeler::CheckSubmitKey(submit_key, "--request-id");
      } else {
        submit_key = labeler::NewSubmitKey();
      }
      *req.mutable_spec() = labeler::CheckedJobSpec(motions, expert, robot, window, grid, ramp, method);
      for (const auto& t : labeler::TasksOfLibrary(req.spec().motions(), window)) *req.add_tasks() = t;
      req.set_submit_key(submit_key);
      const auto reply = client.Call(req, timeout);
      if (reply.existing_job()) {
        const std::string state = reply.jobs_size() > 0 ? reply.jobs(0).state() : "?";
        std::fprintf(stderr, "labeler submit: request id '%s' already made %s (%s): no new job%s\n",
                     submit_key.c_str(), reply.job_id().c_str(), state.c_str(),
                     state == "failed" || state == "cancelled" ? "; a new job needs a new --request-id" : "");
      }
      std::printf("%s\n", reply.job_id().c_str());
      return 0;
    }
    if (status->parsed() || cancel->parsed()) {
      req.set_op(status->parsed() ? labeler::ControlRequest::STATUS : labeler::ControlRequest::CANCEL);
      req.set_job_id(job);
      const auto reply = client.Call(req, timeout);
      for (const auto& s : reply.jobs()) std::printf("%s\n", labeler::FormatJobStatus(s).c_str());
      if (reply.jobs_size() == 0) std::printf("(no jobs)\n");
      return 0;
    }
    req.set_op(labeler::ControlRequest::RESULTS);
    req.set_job_id(job);
    const auto reply = client.Call(req, timeout);
    config::PayloadCapsFile caps;
    if (!caps.ParseFromString(reply.caps_file())) ThrowError("job {}: the coordinator sent an unreadable caps file", job);
    if (results->parsed()) {
      WriteCapsFile(out, caps);
      int windows = 0;
      for (const auto& m : caps.motions()) windows += m.cap_kg_size();
      std::printf("%s: %d motions, %d windows\n", out.c_str(), caps.motions_size(), windows);
      return 0;
    }
    // plot: the caps of one motion and the loads a training env samples under them.
    labeler::ControlRequest sreq;
    sreq.set_op(labeler::ControlRequest::STATUS);
    sreq.set_job_id(job);
    const auto spec = client.Call(sreq, timeout).jobs(0).spec();
    size_t samples = 0;
    labeler::WriteJobTracePlot(spec, caps, motion_name, out, plot_options, &samples);
    std::printf("%s: motion %s, %zu sampled loads at progress %.2f\n", out.c_str(), motion_name.c_str(), samples,
                plot_options.progress);
    return 0;
  } catch (const cluster::HubLost& e) {
    std::fprintf(stderr, "labeler: %s\n", e.what());
    return cluster::kHubLostExitCode;
  } catch (const Error& e) {
    std::fprintf(stderr, "labeler: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "labeler: internal error: %s\n", e.what());
    return 3;
  }
}
