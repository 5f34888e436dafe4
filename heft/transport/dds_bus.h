// The Cyclone DDS Bus (bus.h): one DDS participant per Bus, one DDS type
// (heft/transport/keyed_blob.idl: string key + octet payload) for every
// topic. This header is Cyclone-free; Cyclone stays in the .cc files.
//
// QoS mapping (TopicQos -> DDS), the same on writers and readers:
//   reliability  kReliable -> RELIABLE, max_blocking_time = max_blocking_s;
//                kBestEffort -> BEST_EFFORT
//   history      history_depth == 0 -> KEEP_ALL with resource limits
//                max_samples = max_samples_per_instance = max_queued_samples;
//                else KEEP_LAST(depth), unbounded.
//   durability   VOLATILE / TRANSIENT_LOCAL (late joiners get the writer's
//                history: the latest `depth` per key).
//
// How back-pressure works on DDS: a keep-all reader whose queue is full
// refuses the next sample and Cyclone waits (retrying) until Take makes
// room; meanwhile the writer's unacknowledged data grows until Cyclone's
// WhcHigh (adaptive, 30-500 kB) and Write blocks, returning false after
// max_blocking_s. Nothing is dropped. The writer is therefore ahead of its
// reader by the reader's queue plus up to ~500 kB (at least one sample),
// not by max_queued_samples alone; Cyclone does not bound a keep-all writer
// by its own max_samples. Within one process delivery is direct and Write blocks
// as soon as the reader's queue is full.
//
// The price, and a rule for services: in the reader's process Cyclone waits
// in its receive thread, so while any keep-all reader is full NOTHING else
// reaches that process on that domain: no other topic, and no
// acknowledgements for its own writers, whose Writes then block too. So a
// service must take from each keep-all reader on a thread that never waits
// on one of its own Writes (see the echo peer in
// tests/transport/dds_process_test.cc), and drain topics it does not care
// about rather than leave them full.
//
// Where DDS differs from the memory bus: Take returns samples in write order
// per key (per DDS instance); across keys the order is DDS's instance order,
// not arrival order. Discovery is asynchronous: a writer reaches a reader
// only after matched_readers() > 0, and writes before that are not delivered
// (volatile) or delivered on matching (transient-local). A key is a DDS
// instance that lives as long as its writer: use few keys (a service or
// worker id), not one per version or chunk.
//
// Network configuration: Cyclone's default picks the external interface, which nothing heft
// runs may send on. So either pass a config (the overload below), or set
// CYCLONEDDS_URI, e.g. with EnsureDdsConfig("configs/dds/loopback.xml") at
// the top of main; MakeDdsBus(domain_id) refuses to start without one.
//
// Thread safety: CreateWriter/CreateReader may be called from any thread;
// different threads may use different Writers and Readers concurrently; one
// Reader serializes its Takes. Writers and Readers may outlive their Bus
// (they keep its participant alive).
#pragma once

#include <memory>
#include <string>

#include "heft/transport/bus.h"

namespace heft::transport {

// A Bus on DDS domain `domain_id` configured by $CYCLONEDDS_URI. Throws
// heft::Error if CYCLONEDDS_URI is unset or empty (and this process has no
// Bus on that domain yet), or if Cyclone cannot create the participant
// (bad config, no such interface, no free participant index).
std::unique_ptr<Bus> MakeDdsBus(int domain_id);

// A Bus on `domain_id` configured by `config_xml_or_file`: XML text (starts
// with '<', e.g. DdsConfigXml(...)) or the path of an XML file (relative to
// the working directory). Ignores CYCLONEDDS_URI. A domain is one Cyclone
// instance per process: the first Bus of a domain fixes its configuration
// and later Buses of the same domain share it (their config argument is
// then not applied). Throws heft::Error naming the file if it cannot be
// read, or on a Cyclone error.
std::unique_ptr<Bus> MakeDdsBus(int domain_id, const std::string& config_xml_or_file);

// Sets CYCLONEDDS_URI to file://<absolute path> when it is unset or empty,
// so an operator's CYCLONEDDS_URI still wins. Returns the value in effect.
// Throws heft::Error if the variable is unset and `path` does not exist.
// Call it at the start of main, before any thread starts (setenv).
std::string EnsureDdsConfig(const std::string& path);

}  // namespace heft::transport
