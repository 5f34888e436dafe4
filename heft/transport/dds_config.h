// Cyclone DDS network configuration (the XML Cyclone reads from
// CYCLONEDDS_URI or dds_create_domain), generated from a small struct so
// tests, `heft cluster` and the files under configs/dds/ never drift apart.
//
// Why these settings: Cyclone picks the first multicast-capable interface
// (this machine's external one) by default, and nothing heft runs may send there, so every
// config names its interface or, in containers, relies on the container's
// only interface; multicast is off everywhere (container and netns networks
// do not route it), which makes the unicast peer list the discovery
// mechanism. A peer only needs to be listed on one side: a participant that
// receives a discovery message from an unlisted one answers it directly
// (two processes that list neither each other nor a common address never
// meet).
//
// Generating a config for a network namespace with a veth pair:
//   DdsNetworkOptions o;
//   o.interface_name = "veth-ps";
//   o.peers = {"10.77.0.1", "10.77.0.2"};
//   std::string xml = DdsConfigXml(o);   // MakeDdsBus(domain, xml), or write it
//                                        // to a file for CYCLONEDDS_URI=file://...
// or, from a shell, fill in configs/dds/netns_template.xml (TEMPLATE):
//   peers=$(printf '        <Peer address="%s"/>\n' 10.77.0.1 10.77.0.2)
//   awk -v i=veth-ps -v p="$peers" '/@PEER@/ {print p; next} {gsub("@INTERFACE@", i); print}' TEMPLATE
// The files in configs/dds/ are the helper's output (tests/transport/
// dds_config_test.cc checks that; run it with HEFT_UPDATE_DDS_CONFIGS=1 to
// rewrite them after changing the helper).
#pragma once

#include <string>
#include <vector>

namespace heft::transport {

struct DdsNetworkOptions {
  // Network interface to use ("lo", "veth-ps"); empty lets Cyclone choose,
  // which is only right where there is a single interface (a container).
  std::string interface_name;
  // Unicast discovery peers: IP addresses or host names (compose service
  // names resolve inside the compose network).
  std::vector<std::string> peers;
  bool allow_multicast = false;
  // Participants per host and domain that unicast discovery can reach: with
  // ParticipantIndex=auto each participant takes the next free port pair,
  // and peers are probed on the ports of indices 0..max.
  int max_participant_index = 30;
  // UDP datagram size. 65500 B roughly doubles large-sample throughput over
  // Cyclone's 14720 B default (fewer datagrams per fragmented sample).
  int max_message_size_bytes = 65500;
  // Requested socket receive buffer; the kernel caps it at
  // net.core.rmem_max (4 MiB on the project's machines), which Cyclone
  // accepts silently. This is the setting that makes multi-MB samples work
  // between processes: with Cyclone's 1 MiB request, a fragmented 8 MB
  // sample overflows the buffer, and the retransmits bring it down to
  // ~20 MB/s on loopback (150-250 MB/s with this; a host whose rmem_max is
  // far below 4 MiB needs it raised for the same).
  int socket_receive_buffer_bytes = 8 << 20;
  // Unacknowledged bytes a writer may hold before Write blocks (Cyclone's
  // WhcHigh ceiling, adaptive from 30 kB); 0 keeps Cyclone's 500 kB. 2-32
  // MiB were no faster for 1-8 MB samples on loopback, and the default keeps
  // a writer close to its reader.
  int whc_high_bytes = 0;
};

// Loopback only: interface lo, peer 127.0.0.1 (configs/dds/loopback.xml).
// What every test and local run uses.
DdsNetworkOptions LoopbackDdsOptions();

// A compose network: no interface pin, peers param-server and learner by
// compose service name (configs/dds/container.xml; the param_server
// binary's service is param-server, since Cyclone does not resolve names
// with '_'). Worker replicas find the hubs and are answered by them; to
// reach a replica from a process that it does not contact itself (e.g.
// `heft cluster status`), append its hostname (container id) or IP to
// `peers` (not its container name: replica names contain '_').
DdsNetworkOptions ContainerDdsOptions();

// The labeler farm on a compose network: peer labeler-coordinator by
// service name (configs/dds/labeler_container.xml). Labeler workers
// (replicas) and one-off clients (submit, status, results) contact the
// coordinator, which answers them: the farm scales without listing them.
DdsNetworkOptions LabelerContainerDdsOptions();

// The Cyclone XML for `options` (a complete document: <CycloneDDS> with one
// <Domain id="any">). Throws heft::Error if a field is out of range or an
// interface/peer name is empty or holds characters no name can have.
std::string DdsConfigXml(const DdsNetworkOptions& options);

}  // namespace heft::transport
