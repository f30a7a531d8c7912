#include "metrics.hpp"

#include <cstdio>

namespace d4gr::server {

namespace {
// Prometheus label value escaping: backslash, double quote and newline.
std::string escape_label(const std::string& v) {
  std::string out;
  for (char c : v) {
    if (c == '\\') out += "\\\\";
    else if (c == '"') out += "\\\"";
    else if (c == '\n') out += "\\n";
    else out.push_back(c);
  }
  return out;
}

std::string fmt(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.9g", v);
  return buf;
}
}  // namespace

void histogram::observe(double seconds) noexcept {
  std::size_t i = 0;
  while (i < bounds.size() && seconds > bounds[i]) ++i;
  buckets_[i].fetch_add(1, std::memory_order_relaxed);
  count_.fetch_add(1, std::memory_order_relaxed);
  sum_us_.fetch_add(static_cast<std::uint64_t>(seconds * 1e6), std::memory_order_relaxed);
}

void histogram::render(std::string& out, const std::string& name, const std::string& labels) const {
  std::uint64_t cumulative = 0;
  const std::string sep = labels.empty() ? "" : ",";
  for (std::size_t i = 0; i < bounds.size(); ++i) {
    cumulative += buckets_[i].load(std::memory_order_relaxed);
    out += name + "_bucket{" + labels + sep + "le=\"" + fmt(bounds[i]) + "\"} " + std::to_string(cumulative) + "\n";
  }
  cumulative += buckets_[bounds.size()].load(std::memory_order_relaxed);
  out += name + "_bucket{" + labels + sep + "le=\"+Inf\"} " + std::to_string(cumulative) + "\n";
  const std::string l = labels.empty() ? "" : "{" + labels + "}";
  out += name + "_sum" + l + " " + fmt(static_cast<double>(sum_us_.load(std::memory_order_relaxed)) / 1e6) + "\n";
  out += name + "_count" + l + " " + std::to_string(count_.load(std::memory_order_relaxed)) + "\n";
}

void metrics::count_request(const std::string& route, const std::string& method, int status) {
  std::lock_guard lock(mutex_);
  ++requests_[{route, method, status}];
}

std::string metrics::render(const storage::WriterStats& store, const storage::StoreHealth& health) const {
  std::string out;
  out.reserve(8192);
  out += "# HELP d4gr_http_requests_total HTTP requests by route template, method and status.\n";
  out += "# TYPE d4gr_http_requests_total counter\n";
  {
    std::lock_guard lock(mutex_);
    for (const auto& [k, v] : requests_)
      out += "d4gr_http_requests_total{route=\"" + escape_label(std::get<0>(k)) + "\",method=\"" +
             escape_label(std::get<1>(k)) + "\",status=\"" +
             std::to_string(std::get<2>(k)) + "\"} " + std::to_string(v) + "\n";
  }
  out += "# HELP d4gr_step_duration_seconds One session step: input received to durable reply.\n";
  out += "# TYPE d4gr_step_duration_seconds histogram\n";
  step_sensor_.render(out, "d4gr_step_duration_seconds", "input=\"sensor\"");
  step_speech_.render(out, "d4gr_step_duration_seconds", "input=\"speech\"");
  out += "# HELP d4gr_engine_duration_seconds The engine's part of a step (belief update and policy).\n";
  out += "# TYPE d4gr_engine_duration_seconds histogram\n";
  engine_sensor_.render(out, "d4gr_engine_duration_seconds", "input=\"sensor\"");
  engine_speech_.render(out, "d4gr_engine_duration_seconds", "input=\"speech\"");
  auto gauge = [&](const char* name, const char* help, const char* type, auto value) {
    // Appends, not a chain of operator+: GCC 12 reports a false -Warray-bounds on the chain at -O2.
    out.append("# HELP ").append(name).append(" ").append(help).append("\n# TYPE ").append(name).append(" ");
    out.append(type).append("\n").append(name).append(" ").append(std::to_string(value)).append("\n");
  };
  gauge("d4gr_sessions_open", "Open sessions held by this server.", "gauge", sessions_open.load());
  gauge("d4gr_websocket_connections", "Open WebSocket connections.", "gauge", websocket_connections.load());
  gauge("d4gr_http_connections", "Open HTTP connections (not upgraded).", "gauge", http_connections.load());
  out += "# HELP d4gr_websocket_messages_total WebSocket messages by direction.\n";
  out += "# TYPE d4gr_websocket_messages_total counter\n";
  out += "d4gr_websocket_messages_total{direction=\"in\"} " + std::to_string(ws_messages_in.load()) + "\n";
  out += "d4gr_websocket_messages_total{direction=\"out\"} " + std::to_string(ws_messages_out.load()) + "\n";
  gauge("d4gr_websocket_closed_slow_total", "Connections closed because their write queue was full.", "counter",
        ws_closed_slow.load());
  gauge("d4gr_rate_limited_total", "Inputs refused with 429.", "counter", rate_limited.load());

  out += "# HELP d4gr_sqlite_commit_seconds Group commit latency of the event log (BEGIN to durable COMMIT).\n";
  out += "# TYPE d4gr_sqlite_commit_seconds histogram\n";
  const auto& h = store.commit_latency;
  for (std::size_t i = 0; i < h.bounds_ms.size(); ++i)
    out += "d4gr_sqlite_commit_seconds_bucket{le=\"" + fmt(h.bounds_ms[i] / 1000.0) + "\"} " +
           std::to_string(h.cumulative[i]) + "\n";
  out += "d4gr_sqlite_commit_seconds_bucket{le=\"+Inf\"} " + std::to_string(h.cumulative.back()) + "\n";
  out += "d4gr_sqlite_commit_seconds_sum " + fmt(h.sum_ms / 1000.0) + "\n";
  out += "d4gr_sqlite_commit_seconds_count " + std::to_string(h.count) + "\n";
  gauge("d4gr_sqlite_queue_depth", "Append requests waiting for the writer.", "gauge", store.queue_depth);
  gauge("d4gr_sqlite_transactions_total", "Committed group transactions.", "counter", store.transactions);
  gauge("d4gr_sqlite_events_committed_total", "Events made durable.", "counter", store.events_committed);
  gauge("d4gr_sqlite_requests_failed_total", "Append requests that failed.", "counter", store.requests_failed);
  gauge("d4gr_sqlite_rejected_busy_total", "Appends refused because the queue was full.", "counter", store.rejected_busy);
  gauge("d4gr_sqlite_rejected_unavailable_total", "Appends refused because the store could not write.", "counter",
        store.rejected_unavailable);
  gauge("d4gr_store_writable", "1 while the store can write, 0 while it cannot (disk full, read-only).", "gauge",
        health.writable ? 1 : 0);
  gauge("d4gr_store_unwritable_transitions_total", "Times the store became unable to write.", "counter",
        health.transitions);
  if (current_phase) {
    const auto now = current_phase();
    out += "# HELP d4gr_phase The server's lifecycle phase: 1 for the current one.\n# TYPE d4gr_phase gauge\n";
    for (auto p : all_phases)
      out.append("d4gr_phase{phase=\"").append(to_string(p)).append("\"} ").append(p == now ? "1" : "0").append("\n");
  }
  if (lease_fresh)
    gauge("d4gr_replica_lease_fresh", "1 while this replica's ownership lease is fresh enough to write.", "gauge",
          lease_fresh() ? 1 : 0);
  gauge("d4gr_sessions_claimed_total", "Sessions this replica claimed (taken over, or ownerless).", "counter",
        sessions_claimed.load());
  gauge("d4gr_sessions_relinquished_total", "Sessions this replica lost to another's takeover.", "counter",
        sessions_relinquished.load());
  gauge("d4gr_redirects_total", "Requests answered 307 to the replica that owns their session.", "counter",
        redirects.load());
  return out;
}

}  // namespace d4gr::server
