// d4gr-load: N concurrent sessions, each a WebSocket client sending one sensor
// event per interval (open loop: on a fixed schedule, whether or not the last
// one was answered). Reports throughput and the event -> decision latency
// (send of the sensor frame to receipt of that step's belief frame, which
// carries the decision and is sent only after the step is durable).
//
//   d4gr-load --port P --token ADMIN [--sessions 1000] [--rate 1] [--duration 60]
//             [--warmup 5] [--policy htn] [--domain-file domains/kitchen.json]
//             [--scenario domains/scenarios/kitchen/case11.json] [--threads 1]
//
// Each session replays the scenario's true steps as perfect readings (the
// step's effects), wrapping around at the end. Sessions are created over REST
// with the admin token (one user per session) and ended at the end.
#include <sys/resource.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <nlohmann/json.hpp>

#include "d4gr/api/domain_json.hpp"

namespace net = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = net::ip::tcp;
using json = nlohmann::json;
using clock_type = std::chrono::steady_clock;

namespace {

struct options {
  std::string host = "127.0.0.1";
  unsigned short port = 8080;
  std::string token;
  int sessions = 1000;
  double rate = 1.0;
  double duration = 60;
  double warmup = 5;
  std::string policy = "htn";
  std::string domain_file = "domains/kitchen.json";
  std::string scenario = "domains/scenarios/kitchen/case11.json";
  int threads = 1;
  bool keep = false;  // do not end the sessions afterwards
};

struct stats {
  std::mutex mutex;
  std::vector<double> latencies_ms;  // measured window only
  std::uint64_t sent = 0, sent_measured = 0, decided = 0, decided_measured = 0, errors = 0, closed = 0, questions = 0;
  std::map<std::string, std::uint64_t> error_codes;
};

// Synchronous REST call for the setup phase.
json rest(const options& o, http::verb verb, const std::string& target, const json& body, int& status) {
  net::io_context ioc;
  beast::tcp_stream s(ioc);
  s.connect(tcp::endpoint(net::ip::make_address(o.host), o.port));
  http::request<http::string_body> req{verb, target, 11};
  req.set(http::field::host, o.host);
  req.set(http::field::authorization, "Bearer " + o.token);
  if (!body.is_null()) {
    req.set(http::field::content_type, "application/json");
    req.body() = body.dump();
  }
  req.prepare_payload();
  http::write(s, req);
  beast::flat_buffer buf;
  http::response<http::string_body> res;
  http::read(s, buf, res);
  status = static_cast<int>(res.result_int());
  beast::error_code ec;
  s.socket().shutdown(tcp::socket::shutdown_both, ec);
  return json::parse(res.body(), nullptr, false);
}

class client : public std::enable_shared_from_this<client> {
 public:
  client(net::io_context& ioc, const options& o, stats& st, std::string session, const std::vector<std::string>& frames,
         clock_type::time_point measure_from, clock_type::time_point stop_at, double offset_s)
      : ws_(net::make_strand(ioc)),
        timer_(ws_.get_executor()),
        o_(o),
        st_(st),
        session_(std::move(session)),
        frames_(frames),
        measure_from_(measure_from),
        stop_at_(stop_at),
        offset_s_(offset_s),
        step_(static_cast<std::size_t>(offset_s * 1000) % frames.size()) {}

  void start() {
    auto& s = beast::get_lowest_layer(ws_);
    s.expires_after(std::chrono::seconds(30));
    s.async_connect(tcp::endpoint(net::ip::make_address(o_.host), o_.port),
                    [self = shared_from_this()](beast::error_code ec) { self->on_connect(ec); });
  }
  bool done() const { return finished_; }

 private:
  void on_connect(beast::error_code ec) {
    if (ec) return error("connect: " + ec.message());
    beast::get_lowest_layer(ws_).expires_never();
    websocket::stream_base::timeout t = websocket::stream_base::timeout::suggested(beast::role_type::client);
    ws_.set_option(t);
    ws_.set_option(websocket::stream_base::decorator([tok = o_.token](websocket::request_type& r) {
      r.set(http::field::sec_websocket_protocol, "d4gr.v1, bearer." + tok);
    }));
    ws_.async_handshake(o_.host, "/v1/sessions/" + session_ + "/ws",
                        [self = shared_from_this()](beast::error_code e) { self->on_handshake(e); });
  }
  void on_handshake(beast::error_code ec) {
    if (ec) return error("handshake: " + ec.message());
    next_ = clock_type::now() + std::chrono::duration_cast<clock_type::duration>(std::chrono::duration<double>(offset_s_));
    arm();
    read();
  }
  void arm() {
    timer_.expires_at(next_);
    timer_.async_wait([self = shared_from_this()](beast::error_code ec) {
      if (!ec) self->tick();
    });
  }
  void tick() {
    const auto now = clock_type::now();
    if (now >= stop_at_) {
      stopping_ = true;
      if (pending_.empty()) close();
      return;
    }
    const std::int64_t id = ++counter_;
    pending_[id] = now;
    json f = json::parse(frames_[step_]);
    step_ = (step_ + 1) % frames_.size();
    f["id"] = id;
    queue_.push_back(f.dump());
    {
      std::lock_guard lock(st_.mutex);
      ++st_.sent;
      if (now >= measure_from_) ++st_.sent_measured;
    }
    if (!writing_) write();
    next_ += std::chrono::duration_cast<clock_type::duration>(std::chrono::duration<double>(1.0 / o_.rate));
    arm();
  }
  void write() {
    writing_ = true;
    ws_.text(true);
    ws_.async_write(net::buffer(queue_.front()), [self = shared_from_this()](beast::error_code ec, std::size_t) {
      self->writing_ = false;
      if (ec) return self->error("write: " + ec.message());
      self->queue_.pop_front();
      if (!self->queue_.empty()) self->write();
    });
  }
  void read() {
    ws_.async_read(buf_, [self = shared_from_this()](beast::error_code ec, std::size_t) { self->on_read(ec); });
  }
  void on_read(beast::error_code ec) {
    if (ec) {
      if (!closing_) error("read: " + ec.message());
      finished_ = true;
      timer_.cancel();
      return;
    }
    const auto now = clock_type::now();
    json f = json::parse(beast::buffers_to_string(buf_.data()), nullptr, false);
    buf_.consume(buf_.size());
    // An event ({seq, time, kind, id?, data}) or a control frame ({type: pong | error}).
    const std::string type = f.value("type", "");
    const std::string kind = f.value("kind", "");
    if (kind == "belief" && f.contains("id") && f["id"].is_number_integer()) {
      auto it = pending_.find(f["id"].get<std::int64_t>());
      if (it != pending_.end()) {
        const double ms = std::chrono::duration<double, std::milli>(now - it->second).count();
        std::lock_guard lock(st_.mutex);
        ++st_.decided;
        if (it->second >= measure_from_) {
          ++st_.decided_measured;
          st_.latencies_ms.push_back(ms);
        }
        const json& data = f.contains("data") ? f["data"] : f;
        if (data.is_object() && data.contains("decision") && data["decision"].value("kind", "") == "ask") ++st_.questions;
        pending_.erase(it);
      }
    } else if (type == "error") {
      std::lock_guard lock(st_.mutex);
      ++st_.errors;
      ++st_.error_codes[f.value("code", "?")];
      if (f.contains("id") && f["id"].is_number_integer()) pending_.erase(f["id"].get<std::int64_t>());
    }
    if (stopping_ && pending_.empty()) close();
    read();
  }
  void close() {
    if (closing_) return;
    closing_ = true;
    ws_.async_close(websocket::close_code::normal, [self = shared_from_this()](beast::error_code) {});
  }
  void error(const std::string& what) {
    std::lock_guard lock(st_.mutex);
    ++st_.errors;
    ++st_.error_codes[what.substr(0, what.find(':'))];
    if (st_.errors <= 5) std::fprintf(stderr, "session %s: %s\n", session_.c_str(), what.c_str());
    finished_ = true;
  }

  websocket::stream<beast::tcp_stream> ws_;
  net::steady_timer timer_;
  const options& o_;
  stats& st_;
  std::string session_;
  const std::vector<std::string>& frames_;
  clock_type::time_point measure_from_, stop_at_, next_;
  double offset_s_;
  std::size_t step_;
  beast::flat_buffer buf_;
  std::deque<std::string> queue_;
  bool writing_ = false, stopping_ = false, closing_ = false;
  std::atomic<bool> finished_{false};
  std::int64_t counter_ = 0;
  std::unordered_map<std::int64_t, clock_type::time_point> pending_;
};

double percentile(std::vector<double>& v, double p) {
  if (v.empty()) return 0;
  const auto k = static_cast<std::size_t>(std::min<double>(static_cast<double>(v.size() - 1), p * static_cast<double>(v.size())));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

bool parse_args(int argc, char** argv, options& o) {
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    auto val = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "%s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--host") o.host = val();
    else if (a == "--port") o.port = static_cast<unsigned short>(std::stoi(val()));
    else if (a == "--token") o.token = val();
    else if (a == "--sessions") o.sessions = std::stoi(val());
    else if (a == "--rate") o.rate = std::stod(val());
    else if (a == "--duration") o.duration = std::stod(val());
    else if (a == "--warmup") o.warmup = std::stod(val());
    else if (a == "--policy") o.policy = val();
    else if (a == "--domain-file") o.domain_file = val();
    else if (a == "--scenario") o.scenario = val();
    else if (a == "--threads") o.threads = std::stoi(val());
    else if (a == "--keep") o.keep = true;
    else {
      std::fprintf(stderr, "unknown argument %s\n", a.c_str());
      return false;
    }
  }
  if (o.token.empty()) {
    if (const char* t = std::getenv("D4GR_TOKEN")) o.token = t;
  }
  return !o.token.empty();
}

}  // namespace

int main(int argc, char** argv) {
  options o;
  if (!parse_args(argc, argv, o)) {
    std::fprintf(stderr, "usage: d4gr-load --port P --token ADMIN_TOKEN [--sessions N] [--rate R] [--duration S] ...\n");
    return 2;
  }
  // One socket per session: raise the descriptor limit to the hard limit.
  rlimit rl{};
  if (getrlimit(RLIMIT_NOFILE, &rl) == 0 && rl.rlim_cur < rl.rlim_max) {
    rl.rlim_cur = rl.rlim_max;
    setrlimit(RLIMIT_NOFILE, &rl);
  }
  // The frames: the scenario's steps as readings.
  auto dl = d4gr::api::load_domain_file(o.domain_file);
  if (auto* e = std::get_if<d4gr::api::LoadError>(&dl)) return std::fprintf(stderr, "%s\n", e->summary().c_str()), 1;
  auto domain = std::get<std::shared_ptr<const d4gr::Domain>>(dl);
  auto sl = d4gr::api::load_scenario_file(o.scenario, *domain);
  if (auto* e = std::get_if<d4gr::api::LoadError>(&sl)) return std::fprintf(stderr, "%s\n", e->summary().c_str()), 1;
  const auto& scenario = std::get<d4gr::Scenario>(sl);
  std::vector<std::string> frames;
  for (const auto& st : scenario.steps) {
    json readings = json::object();
    for (const auto& eff : domain->steps[static_cast<std::size_t>(st.step)].effect) {
      const auto& a = domain->attributes[static_cast<std::size_t>(eff.attribute)];
      readings[a.id] = a.values[static_cast<std::size_t>(eff.value)];
    }
    frames.push_back(json{{"type", "sensor"}, {"readings", readings}}.dump());
  }

  // Sessions, one user each.
  std::vector<std::string> ids;
  const auto run_tag = std::to_string(std::chrono::system_clock::now().time_since_epoch().count() % 100000000);
  const auto t_setup = clock_type::now();
  for (int i = 0; i < o.sessions; ++i) {
    int status = 0;
    auto r = rest(o, http::verb::post, "/v1/sessions",
                  {{"domain", domain->name}, {"policy", o.policy}, {"seed", i}, {"user_id", "load-" + run_tag + "-" + std::to_string(i)}},
                  status);
    if (status != 201) return std::fprintf(stderr, "create session: %d %s\n", status, r.dump().c_str()), 1;
    ids.push_back(r["id"].get<std::string>());
  }
  std::fprintf(stderr, "created %d sessions in %.1f s\n", o.sessions,
               std::chrono::duration<double>(clock_type::now() - t_setup).count());

  net::io_context ioc(o.threads);
  stats st;
  const auto start = clock_type::now() + std::chrono::seconds(2);  // connect first
  const auto measure_from = start + std::chrono::duration_cast<clock_type::duration>(std::chrono::duration<double>(o.warmup));
  const auto stop_at = measure_from + std::chrono::duration_cast<clock_type::duration>(std::chrono::duration<double>(o.duration));
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> spread(0.0, 1.0 / o.rate);
  std::vector<std::shared_ptr<client>> clients;
  const double lead = std::chrono::duration<double>(start - clock_type::now()).count();
  for (const auto& id : ids) {
    auto c = std::make_shared<client>(ioc, o, st, id, frames, measure_from, stop_at, lead + spread(rng));
    clients.push_back(c);
    c->start();
  }
  std::vector<std::thread> threads;
  for (int i = 1; i < o.threads; ++i) threads.emplace_back([&] { ioc.run(); });
  ioc.run();
  for (auto& t : threads) t.join();

  if (!o.keep)
    for (const auto& id : ids) {
      int status = 0;
      rest(o, http::verb::delete_, "/v1/sessions/" + id, nullptr, status);
    }

  std::lock_guard lock(st.mutex);
  auto& v = st.latencies_ms;
  const double p50 = percentile(v, 0.50), p90 = percentile(v, 0.90), p99 = percentile(v, 0.99), p999 = percentile(v, 0.999);
  const double mx = v.empty() ? 0 : *std::max_element(v.begin(), v.end());
  const double throughput = static_cast<double>(st.decided_measured) / o.duration;
  const std::uint64_t missing = st.sent_measured > st.decided_measured ? st.sent_measured - st.decided_measured : 0;
  std::printf("policy=%s sessions=%d rate=%.3g/s/session duration=%.0fs offered=%.1f ev/s\n", o.policy.c_str(), o.sessions,
              o.rate, o.duration, o.sessions * o.rate);
  std::printf("throughput=%.1f decisions/s  latency ms: p50=%.2f p90=%.2f p99=%.2f p99.9=%.2f max=%.2f\n", throughput, p50,
              p90, p99, p999, mx);
  std::printf("sent=%llu decided=%llu unanswered=%llu errors=%llu questions=%llu\n",
              static_cast<unsigned long long>(st.sent_measured), static_cast<unsigned long long>(st.decided_measured),
              static_cast<unsigned long long>(missing), static_cast<unsigned long long>(st.errors),
              static_cast<unsigned long long>(st.questions));
  json summary{{"policy", o.policy}, {"sessions", o.sessions}, {"rate", o.rate}, {"duration_s", o.duration},
               {"throughput", throughput}, {"p50_ms", p50}, {"p90_ms", p90}, {"p99_ms", p99}, {"p999_ms", p999},
               {"max_ms", mx}, {"sent", st.sent_measured}, {"decided", st.decided_measured}, {"unanswered", missing},
               {"errors", st.errors}, {"error_codes", st.error_codes}, {"questions", st.questions}};
  std::printf("%s\n", summary.dump().c_str());
  return st.errors == 0 && missing == 0 ? 0 : 1;
}
