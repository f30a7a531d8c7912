#include "d4gr/api/domain_json.hpp"
#include "d4gr/api/rules.hpp"
#include "json_error.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <map>
#include <optional>
#include <set>
#include <sstream>
#include <utility>

namespace d4gr::api {

namespace {

using nlohmann::json;

// ---------------------------------------------------------------------------
// JSON pointers and text parsing

std::string member_path(std::string_view parent, std::string_view member) {
  std::string out(parent);
  out += '/';
  for (char c : member) {
    if (c == '~') out += "~0";
    else if (c == '/') out += "~1";
    else out += c;
  }
  return out;
}

std::string index_path(std::string_view parent, std::size_t index) {
  return std::string(parent) + "/" + std::to_string(index);
}

std::string in_quotes(std::string_view s) { return "\"" + std::string(s) + "\""; }

// Parses JSON text, reporting every member name that occurs twice in one
// object (the parser itself would silently keep the last one). Malformed
// text gives exactly one problem, at path "".
std::optional<json> parse_text(std::string_view text, std::vector<DomainProblem>& problems) {
  struct Frame {
    bool array = false;
    std::size_t index = 0;
    std::string path;
    std::set<std::string> keys;
    std::string key;
  };
  std::vector<Frame> stack;
  std::vector<DomainProblem> duplicates;
  auto child_path = [&stack]() -> std::string {
    if (stack.empty()) return "";
    auto& top = stack.back();
    if (top.array) return index_path(top.path, top.index++);
    return member_path(top.path, top.key);
  };
  json::parser_callback_t callback = [&](int /*depth*/, json::parse_event_t event, json& parsed) {
    switch (event) {
      case json::parse_event_t::object_start:
      case json::parse_event_t::array_start: {
        Frame f;
        f.array = event == json::parse_event_t::array_start;
        f.path = child_path();
        stack.push_back(std::move(f));
        break;
      }
      case json::parse_event_t::key: {
        auto& top = stack.back();
        top.key = parsed.get<std::string>();
        if (!top.keys.insert(top.key).second)
          duplicates.push_back({member_path(top.path, top.key), "the member " + in_quotes(top.key) + " occurs more than once"});
        break;
      }
      case json::parse_event_t::value:
        if (!stack.empty() && stack.back().array) ++stack.back().index;
        break;
      case json::parse_event_t::object_end:
      case json::parse_event_t::array_end:
        if (!stack.empty()) stack.pop_back();
        break;
    }
    return true;
  };
  try {
    json doc = json::parse(text.begin(), text.end(), callback);
    problems.insert(problems.end(), duplicates.begin(), duplicates.end());
    return doc;
  } catch (const json::exception& e) {  // parse_error, and out_of_range for 1e400
    const std::string what = detail::json_error_detail(e);
    problems.push_back({"", "malformed JSON: " + what});
    return std::nullopt;
  }
}

std::optional<std::string> read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return std::nullopt;
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) return std::nullopt;
  return ss.str();
}

bool is_identifier(std::string_view s) {
  if (s.empty() || !std::isalpha(static_cast<unsigned char>(s[0]))) return false;
  return std::all_of(s.begin(), s.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_';
  });
}

std::string type_name(const json& v) {
  switch (v.type()) {
    case json::value_t::null: return "null";
    case json::value_t::boolean: return "a boolean";
    case json::value_t::string: return "a string";
    case json::value_t::array: return "an array";
    case json::value_t::object: return "an object";
    case json::value_t::number_integer:
    case json::value_t::number_unsigned:
    case json::value_t::number_float: return "a number";
    default: return "an unsupported value";
  }
}

// ---------------------------------------------------------------------------
// Checked access to a document. `fatal` problems mean the model could not be
// built faithfully (unknown names, wrong types); the others (ranges, sums,
// empty lists) still allow running the engine's own checks.

class Reader {
 public:
  std::vector<DomainProblem> problems;
  bool fatal = false;

  void fail(std::string path, std::string message, bool is_fatal = true) {
    problems.push_back({std::move(path), std::move(message)});
    if (is_fatal) fatal = true;
  }

  // `v` must be an object whose members are all in `allowed`.
  bool object(const json& v, const std::string& path, std::initializer_list<std::string_view> allowed) {
    if (!v.is_object()) {
      fail(path, "must be an object, not " + type_name(v));
      return false;
    }
    for (const auto& item : v.items()) {
      if (std::find(allowed.begin(), allowed.end(), item.key()) == allowed.end())
        fail(member_path(path, item.key()), "unknown member " + in_quotes(item.key()), false);
    }
    return true;
  }

  const json* member(const json& obj, const std::string& path, std::string_view key, bool required) {
    auto it = obj.find(key);
    if (it == obj.end()) {
      if (required) fail(member_path(path, key), "is required but missing");
      return nullptr;
    }
    return &*it;
  }

  std::optional<std::string> string(const json& obj, const std::string& path, std::string_view key, bool required,
                                    bool fatal_type = true) {
    const json* v = member(obj, path, key, required);
    if (!v) return std::nullopt;
    if (!v->is_string()) {
      fail(member_path(path, key), "must be a string, not " + type_name(*v), fatal_type);
      return std::nullopt;
    }
    return v->get<std::string>();
  }

  const json* array(const json& obj, const std::string& path, std::string_view key, bool required) {
    const json* v = member(obj, path, key, required);
    if (!v) return nullptr;
    if (!v->is_array()) {
      fail(member_path(path, key), "must be an array, not " + type_name(*v));
      return nullptr;
    }
    return v;
  }

  // An array of strings; null if absent or malformed.
  std::optional<std::vector<std::string>> strings(const json& obj, const std::string& path, std::string_view key,
                                                  bool required) {
    const json* v = array(obj, path, key, required);
    if (!v) return std::nullopt;
    std::vector<std::string> out;
    bool ok = true;
    const std::string p = member_path(path, key);
    for (std::size_t i = 0; i < v->size(); ++i) {
      const json& e = (*v)[i];
      if (!e.is_string()) {
        fail(index_path(p, i), "must be a string, not " + type_name(e));
        ok = false;
      } else {
        out.push_back(e.get<std::string>());
      }
    }
    if (!ok) return std::nullopt;
    return out;
  }
};

bool valid_probability(double p) { return std::isfinite(p) && p >= 0.0 && p <= 1.0; }

std::string join(const std::vector<std::string>& v) {
  std::string out;
  for (const auto& s : v) out += (out.empty() ? "" : ", ") + s;
  return out;
}

// ---------------------------------------------------------------------------
// Domain documents

class DomainBuilder {
 public:
  DomainLoad build(const json& doc);

 private:
  Reader r_;
  std::shared_ptr<Domain> d_ = std::make_shared<Domain>();
  std::vector<std::string> attribute_paths_;  // indexed by AttributeId
  std::map<std::string, AttributeId, std::less<>> attribute_ids_;
  std::set<std::string, std::less<>> object_names_;
  std::map<std::string, TaskId, std::less<>> tasks_;

  void read_objects(const json& doc);
  void read_attribute(const json& a, const std::string& path, const std::string& object);
  std::optional<AttributeId> resolve(std::string_view sensor_id, const std::string& path);
  std::optional<ValueId> value_of(AttributeId a, std::string_view value, const std::string& path);
  std::vector<Condition> read_conditions(const json& owner, const std::string& path);
  std::vector<Effect> read_effects(const json& owner, const std::string& path);
  void read_steps(const json& doc);
  void read_methods(const json& doc);
  std::string map_engine_path(const std::string& path) const;
};

DomainLoad DomainBuilder::build(const json& doc) {
  if (!r_.object(doc, "", {"format", "version", "name", "title", "notes", "default_reliability", "objects", "steps",
                           "methods"}))
    return LoadError{r_.problems};

  if (auto f = r_.string(doc, "", "format", true); f && *f != "d4gr-domain")
    r_.fail("/format", "must be \"d4gr-domain\", not " + in_quotes(*f));
  if (const json* v = r_.member(doc, "", "version", true)) {
    if (!v->is_number_integer()) r_.fail("/version", "must be the integer 1, not " + type_name(*v));
    else if (v->get<std::int64_t>() != 1) r_.fail("/version", "version " + v->dump() + " is not supported (only 1)");
  }
  if (auto n = r_.string(doc, "", "name", true)) {
    if (!valid_domain_name(*n))
      r_.fail("/name", in_quotes(*n) + " is not a domain name (" + std::string(kDomainNameRule) + ")", false);
    d_->name = *n;
  }
  if (auto t = r_.string(doc, "", "title", false, false)) d_->title = *t;
  if (auto notes = r_.strings(doc, "", "notes", false)) d_->notes = *notes;
  if (const json* v = r_.member(doc, "", "default_reliability", false)) {
    if (!v->is_number()) {
      r_.fail("/default_reliability", "must be a number, not " + type_name(*v));
    } else {
      d_->default_reliability = v->get<double>();
      if (!(d_->default_reliability > 0.5 && d_->default_reliability <= 1.0))
        r_.fail("/default_reliability", "must be in (0.5, 1], not " + v->dump(), false);
    }
  }
  d_->format_version = 1;

  read_objects(doc);
  read_steps(doc);
  read_methods(doc);

  if (!r_.fatal) {
    d_->finalize();
    // Engine checks; a problem at a path already reported above (or inside a
    // reported belief/precondition/effect) would only repeat it.
    for (auto& p : validate(*d_)) {
      p.path = map_engine_path(p.path);
      bool repeated = false;
      for (const auto& q : r_.problems) {
        if (q.path == p.path) repeated = true;
        const auto last = p.path.substr(p.path.rfind('/') + 1);
        if ((last == "belief" || last == "precondition" || last == "effect") && q.path.rfind(p.path + "/", 0) == 0)
          repeated = true;
      }
      if (!repeated) r_.problems.push_back(std::move(p));
    }
  }
  if (!r_.problems.empty()) return LoadError{std::move(r_.problems)};
  return std::shared_ptr<const Domain>(std::move(d_));
}

std::string DomainBuilder::map_engine_path(const std::string& path) const {
  static constexpr std::string_view prefix = "/attributes/";
  if (path.rfind(prefix, 0) != 0) return path;
  const auto rest = path.substr(prefix.size());
  const auto slash = rest.find('/');
  const auto id = rest.substr(0, slash);
  auto it = attribute_ids_.find(id);
  if (it == attribute_ids_.end()) return path;
  return attribute_paths_[static_cast<std::size_t>(it->second)] + (slash == std::string::npos ? "" : rest.substr(slash));
}

void DomainBuilder::read_objects(const json& doc) {
  const json* objects = r_.array(doc, "", "objects", true);
  if (!objects) return;
  for (std::size_t i = 0; i < objects->size(); ++i) {
    const json& o = (*objects)[i];
    const std::string path = index_path("/objects", i);
    if (!r_.object(o, path, {"name", "text", "attributes"})) continue;
    std::string name;
    if (auto n = r_.string(o, path, "name", true)) {
      name = *n;
      if (!is_identifier(name))
        r_.fail(path + "/name", in_quotes(name) + " is not a name (letters, digits and '_', starting with a letter)");
      else if (!object_names_.insert(name).second)
        r_.fail(path + "/name", "duplicate object name " + in_quotes(name));
    }
    const auto text = r_.string(o, path, "text", false, false);
    d_->objects.push_back({name, text ? *text : std::string()});
    const json* attributes = r_.array(o, path, "attributes", true);
    if (!attributes) continue;
    if (attributes->empty()) r_.fail(path + "/attributes", "object " + in_quotes(name) + " has no attributes", false);
    std::set<std::string> seen;
    for (std::size_t j = 0; j < attributes->size(); ++j) {
      const std::string apath = index_path(path + "/attributes", j);
      const json& a = (*attributes)[j];
      if (a.is_object() && a.contains("name") && a["name"].is_string() &&
          !seen.insert(a["name"].get<std::string>()).second) {
        r_.fail(apath + "/name", "duplicate attribute name " + in_quotes(a["name"].get<std::string>()) + " in object " +
                                     in_quotes(name));
      }
      read_attribute(a, apath, name);
    }
  }
}

void DomainBuilder::read_attribute(const json& a, const std::string& path, const std::string& object) {
  Attribute attr;
  attr.object = object;
  const auto id = static_cast<AttributeId>(d_->attributes.size());
  // Reserve the slot first so ids and paths stay aligned even if this one is broken.
  d_->attributes.emplace_back();
  attribute_paths_.push_back(path);
  if (!r_.object(a, path, {"name", "values", "belief", "true", "sensor"})) return;
  if (auto n = r_.string(a, path, "name", true)) {
    attr.name = *n;
    if (!is_identifier(attr.name))
      r_.fail(path + "/name", in_quotes(attr.name) + " is not a name (letters, digits and '_', starting with a letter)");
  }
  attr.id = object + "." + attr.name;
  attribute_ids_.emplace(attr.id, id);

  bool values_ok = false;
  if (auto values = r_.strings(a, path, "values", true)) {
    values_ok = true;
    if (values->empty()) {
      r_.fail(path + "/values", attr.id + " has no values");
      values_ok = false;
    }
    std::set<std::string> seen;
    for (std::size_t k = 0; k < values->size(); ++k) {
      const auto& v = (*values)[k];
      if (v.empty()) {
        r_.fail(index_path(path + "/values", k), "a value must not be empty");
        values_ok = false;
      } else if (!seen.insert(v).second) {
        r_.fail(index_path(path + "/values", k), "duplicate value " + in_quotes(v));
        values_ok = false;
      }
    }
    attr.values = *values;
  }
  attr.initial_belief.assign(attr.values.size(), 0.0);
  if (const json* belief = r_.member(a, path, "belief", true)) {
    const std::string bpath = path + "/belief";
    if (!belief->is_object()) {
      r_.fail(bpath, "must be an object mapping values to probabilities, not " + type_name(*belief));
    } else if (values_ok) {
      bool all_ok = true;
      double sum = 0.0;
      for (const auto& item : belief->items()) {
        const std::string vpath = member_path(bpath, item.key());
        auto v = attr.find_value(item.key());
        if (!v) {
          r_.fail(vpath, "unknown value " + in_quotes(item.key()) + " of " + attr.id + " (its values: " +
                             join(attr.values) + ")");
          all_ok = false;
          continue;
        }
        if (!item.value().is_number()) {
          r_.fail(vpath, "must be a probability (a number), not " + type_name(item.value()));
          all_ok = false;
          continue;
        }
        const double p = item.value().get<double>();
        if (!valid_probability(p)) {
          r_.fail(vpath, "probability " + item.value().dump() + " is outside [0, 1]", false);
          all_ok = false;
        }
        attr.initial_belief[static_cast<std::size_t>(*v)] = p;
        sum += p;
      }
      if (all_ok && std::fabs(sum - 1.0) > 1e-6) {
        std::ostringstream s;
        s << "the belief of " << attr.id << " sums to " << sum << ", not 1";
        r_.fail(bpath, s.str(), false);
      }
    }
  }
  if (auto t = r_.string(a, path, "true", true); t && values_ok) {
    if (auto v = attr.find_value(*t)) attr.initial_true = *v;
    else r_.fail(path + "/true", "unknown value " + in_quotes(*t) + " of " + attr.id + " (its values: " + join(attr.values) + ")");
  }
  attr.initial_reading = attr.initial_true;
  attr.has_sensor = false;
  if (const json* sensor = r_.member(a, path, "sensor", false); sensor && !sensor->is_null()) {
    const std::string spath = path + "/sensor";
    if (r_.object(*sensor, spath, {"reliability", "initial_reading"})) {
      attr.has_sensor = true;
      if (const json* rel = r_.member(*sensor, spath, "reliability", true)) {
        if (rel->is_string() && rel->get<std::string>() == "nominal") {
          attr.nominal_sensor = true;
        } else if (rel->is_number()) {
          attr.nominal_sensor = false;
          attr.fixed_reliability = rel->get<double>();
          if (!(attr.fixed_reliability >= 0.5 && attr.fixed_reliability <= 1.0))
            r_.fail(spath + "/reliability", "reliability " + rel->dump() + " is outside [0.5, 1]", false);
        } else {
          r_.fail(spath + "/reliability", "must be \"nominal\" or a number in [0.5, 1], not " +
                                              (rel->is_string() ? in_quotes(rel->get<std::string>()) : type_name(*rel)));
        }
      }
      if (auto reading = r_.string(*sensor, spath, "initial_reading", false); reading && values_ok) {
        if (auto v = attr.find_value(*reading)) attr.initial_reading = *v;
        else r_.fail(spath + "/initial_reading", "unknown value " + in_quotes(*reading) + " of " + attr.id);
      }
    }
  }
  d_->attributes[static_cast<std::size_t>(id)] = std::move(attr);
}

std::optional<AttributeId> DomainBuilder::resolve(std::string_view sensor_id, const std::string& path) {
  if (auto it = attribute_ids_.find(sensor_id); it != attribute_ids_.end()) return it->second;
  const auto dot = sensor_id.find('.');
  if (dot == std::string_view::npos) {
    r_.fail(path, in_quotes(sensor_id) + " is not a sensor id (object.attribute)");
  } else {
    const auto object = sensor_id.substr(0, dot);
    if (!object_names_.count(object))
      r_.fail(path, "unknown object " + in_quotes(object));
    else
      r_.fail(path, "object " + in_quotes(object) + " has no attribute " + in_quotes(sensor_id.substr(dot + 1)));
  }
  return std::nullopt;
}

std::optional<ValueId> DomainBuilder::value_of(AttributeId a, std::string_view value, const std::string& path) {
  const auto& attr = d_->attributes[static_cast<std::size_t>(a)];
  if (auto v = attr.find_value(value)) return v;
  r_.fail(path, "unknown value " + in_quotes(value) + " of " + attr.id + " (its values: " + join(attr.values) + ")");
  return std::nullopt;
}

std::vector<Condition> DomainBuilder::read_conditions(const json& owner, const std::string& path) {
  std::vector<Condition> out;
  const json* cond = r_.member(owner, path, "precondition", false);
  if (!cond) return out;
  const std::string cpath = path + "/precondition";
  if (!cond->is_object()) {
    r_.fail(cpath, "must be an object mapping sensor ids to values, not " + type_name(*cond));
    return out;
  }
  for (const auto& item : cond->items()) {
    const std::string kpath = member_path(cpath, item.key());
    auto a = resolve(item.key(), kpath);
    if (!a) continue;
    Condition c;
    c.attribute = *a;
    const json& v = item.value();
    if (v.is_string()) {
      if (auto id = value_of(*a, v.get<std::string>(), kpath)) c.allowed.push_back(*id);
    } else if (v.is_array()) {
      if (v.empty()) r_.fail(kpath, "allows no value at all");
      for (std::size_t k = 0; k < v.size(); ++k) {
        const std::string epath = index_path(kpath, k);
        if (!v[k].is_string()) {
          r_.fail(epath, "must be a value (a string), not " + type_name(v[k]));
          continue;
        }
        if (auto id = value_of(*a, v[k].get<std::string>(), epath)) {
          if (std::find(c.allowed.begin(), c.allowed.end(), *id) != c.allowed.end())
            r_.fail(epath, "value " + v[k].dump() + " is listed twice", false);
          else
            c.allowed.push_back(*id);
        }
      }
    } else {
      r_.fail(kpath, "must be a value or an array of values, not " + type_name(v));
      continue;
    }
    std::sort(c.allowed.begin(), c.allowed.end());
    if (!c.allowed.empty()) out.push_back(std::move(c));
  }
  std::sort(out.begin(), out.end(), [](const Condition& x, const Condition& y) { return x.attribute < y.attribute; });
  return out;
}

std::vector<Effect> DomainBuilder::read_effects(const json& owner, const std::string& path) {
  std::vector<Effect> out;
  const json* eff = r_.member(owner, path, "effect", true);
  if (!eff) return out;
  const std::string epath = path + "/effect";
  if (!eff->is_object()) {
    r_.fail(epath, "must be an object mapping sensor ids to values, not " + type_name(*eff));
    return out;
  }
  if (eff->empty()) r_.fail(epath, "a step must have at least one effect", false);
  for (const auto& item : eff->items()) {
    const std::string kpath = member_path(epath, item.key());
    auto a = resolve(item.key(), kpath);
    if (!a) continue;
    if (!item.value().is_string()) {
      r_.fail(kpath, "must be the value the step sets (a string), not " + type_name(item.value()));
      continue;
    }
    if (auto v = value_of(*a, item.value().get<std::string>(), kpath)) out.push_back({*a, *v});
  }
  std::sort(out.begin(), out.end(), [](const Effect& x, const Effect& y) { return x.attribute < y.attribute; });
  return out;
}

void DomainBuilder::read_steps(const json& doc) {
  const json* steps = r_.array(doc, "", "steps", true);
  if (!steps) return;
  for (std::size_t i = 0; i < steps->size(); ++i) {
    const json& s = (*steps)[i];
    const std::string path = index_path("/steps", i);
    d_->steps.emplace_back();
    Step step;
    if (r_.object(s, path, {"name", "text", "precondition", "effect"})) {
      if (auto n = r_.string(s, path, "name", true)) {
        step.name = *n;
        if (!is_identifier(step.name))
          r_.fail(path + "/name", in_quotes(step.name) + " is not a name (letters, digits and '_', starting with a letter)");
        else if (!tasks_.emplace(step.name, static_cast<TaskId>(i)).second)
          r_.fail(path + "/name", "duplicate step name " + in_quotes(step.name));
      }
      if (auto t = r_.string(s, path, "text", true, false)) {
        step.text = *t;
        if (t->empty()) r_.fail(path + "/text", "must not be empty", false);
      }
      step.precondition = read_conditions(s, path);
      step.effect = read_effects(s, path);
    }
    d_->steps.back() = std::move(step);
  }
}

void DomainBuilder::read_methods(const json& doc) {
  const json* methods = r_.array(doc, "", "methods", true);
  if (!methods) return;
  const auto step_count = static_cast<TaskId>(d_->steps.size());
  // First pass: every method's name, so subtasks may name methods defined later.
  d_->methods.resize(methods->size());
  for (std::size_t m = 0; m < methods->size(); ++m) {
    const json& mj = (*methods)[m];
    const std::string path = index_path("/methods", m);
    if (!mj.is_object() || !mj.contains("name") || !mj["name"].is_string()) continue;
    auto name = mj["name"].get<std::string>();
    d_->methods[m].name = name;
    if (!is_identifier(name)) {
      r_.fail(path + "/name", in_quotes(name) + " is not a name (letters, digits and '_', starting with a letter)");
    } else if (auto it = tasks_.find(name); it != tasks_.end()) {
      r_.fail(path + "/name", "duplicate name " + in_quotes(name) + " (already used by " +
                                  (it->second < step_count ? "a step" : "another method") + ")");
    } else {
      tasks_.emplace(name, step_count + static_cast<TaskId>(m));
    }
  }
  for (std::size_t m = 0; m < methods->size(); ++m) {
    const json& mj = (*methods)[m];
    const std::string path = index_path("/methods", m);
    Method& method = d_->methods[m];
    if (!r_.object(mj, path, {"name", "text", "goal", "start_steps", "branches"})) continue;
    if (const json* n = r_.member(mj, path, "name", true); n && !n->is_string())
      r_.fail(path + "/name", "must be a string, not " + type_name(*n));
    if (auto t = r_.string(mj, path, "text", true, false)) {
      method.text = *t;
      if (t->empty()) r_.fail(path + "/text", "must not be empty", false);
    }
    if (const json* g = r_.member(mj, path, "goal", false)) {
      if (!g->is_boolean()) r_.fail(path + "/goal", "must be true or false, not " + type_name(*g));
      else method.goal = g->get<bool>();
    }
    bool starts_ok = true;
    const bool has_starts = mj.contains("start_steps");
    if (auto starts = r_.strings(mj, path, "start_steps", false)) {
      for (std::size_t k = 0; k < starts->size(); ++k) {
        const std::string spath = index_path(path + "/start_steps", k);
        const auto& s = (*starts)[k];
        auto it = tasks_.find(s);
        if (it == tasks_.end()) {
          r_.fail(spath, "unknown step " + in_quotes(s));
          starts_ok = false;
        } else if (it->second >= step_count) {
          r_.fail(spath, in_quotes(s) + " is a method; start steps must be primitive steps");
          starts_ok = false;
        } else if (std::find(method.start_steps.begin(), method.start_steps.end(), it->second) !=
                   method.start_steps.end()) {
          r_.fail(spath, "start step " + in_quotes(s) + " is listed twice", false);
        } else {
          method.start_steps.push_back(it->second);
        }
      }
    } else if (has_starts) {
      starts_ok = false;
    }
    if (method.goal && method.start_steps.empty() && starts_ok)
      r_.fail(path + "/start_steps", "goal " + in_quotes(method.name) + " needs at least one start step", false);
    if (!method.goal && !method.start_steps.empty())
      r_.fail(path + "/start_steps", in_quotes(method.name) + " is not a goal but lists start steps", false);

    const json* branches = r_.array(mj, path, "branches", true);
    if (!branches) continue;
    if (branches->empty())
      r_.fail(path + "/branches", (method.goal ? "goal " : "method ") + in_quotes(method.name) + " has no branch", false);
    for (std::size_t b = 0; b < branches->size(); ++b) {
      const json& bj = (*branches)[b];
      const std::string bpath = index_path(path + "/branches", b);
      Branch branch;
      if (!r_.object(bj, bpath, {"precondition", "subtasks"})) {
        method.branches.push_back(std::move(branch));
        continue;
      }
      branch.precondition = read_conditions(bj, bpath);
      const json* subtasks = r_.array(bj, bpath, "subtasks", true);
      if (subtasks) {
        if (subtasks->empty()) r_.fail(bpath + "/subtasks", "a branch needs at least one subtask", false);
        // Tasks first (so `after` can name any sibling), then the ordering.
        std::vector<std::string> names(subtasks->size());
        for (std::size_t k = 0; k < subtasks->size(); ++k) {
          const json& sj = (*subtasks)[k];
          const std::string kpath = index_path(bpath + "/subtasks", k);
          Subtask sub;
          sub.task = -1;
          if (r_.object(sj, kpath, {"task", "after"})) {
            if (auto t = r_.string(sj, kpath, "task", true)) {
              names[k] = *t;
              auto it = tasks_.find(*t);
              if (it == tasks_.end()) r_.fail(kpath + "/task", "unknown task " + in_quotes(*t));
              else sub.task = it->second;
              for (std::size_t q = 0; q < k; ++q)
                if (names[q] == *t) r_.fail(kpath + "/task", "task " + in_quotes(*t) + " occurs twice in this branch");
            }
          }
          branch.subtasks.push_back(std::move(sub));
        }
        for (std::size_t k = 0; k < subtasks->size(); ++k) {
          const json& sj = (*subtasks)[k];
          if (!sj.is_object()) continue;
          const std::string kpath = index_path(bpath + "/subtasks", k);
          auto after = r_.strings(sj, kpath, "after", false);
          if (!after) continue;
          for (std::size_t q = 0; q < after->size(); ++q) {
            const std::string apath = index_path(kpath + "/after", q);
            const auto& a = (*after)[q];
            auto pos = std::find(names.begin(), names.end(), a);
            if (a == names[k]) {
              r_.fail(apath, in_quotes(a) + " cannot come after itself");
            } else if (pos == names.end()) {
              r_.fail(apath, in_quotes(a) + " is not a sibling task in this branch");
            } else {
              const auto slot = static_cast<std::int32_t>(pos - names.begin());
              auto& list = branch.subtasks[k].after;
              if (std::find(list.begin(), list.end(), slot) != list.end())
                r_.fail(apath, in_quotes(a) + " is listed twice", false);
              else
                list.push_back(slot);
            }
          }
        }
      }
      method.branches.push_back(std::move(branch));
    }
  }
}

// ---------------------------------------------------------------------------
// Writing

json conditions_json(const Domain& d, const std::vector<Condition>& conditions) {
  json out = json::object();
  for (const auto& c : conditions) {
    const auto& attr = d.attributes[static_cast<std::size_t>(c.attribute)];
    if (c.allowed.size() == 1) {
      out[attr.id] = attr.values[static_cast<std::size_t>(c.allowed[0])];
    } else {
      json list = json::array();
      for (auto v : c.allowed) list.push_back(attr.values[static_cast<std::size_t>(v)]);
      out[attr.id] = std::move(list);
    }
  }
  return out;
}

// ---------------------------------------------------------------------------
// Scenarios

ScenarioLoad build_scenario(const json& doc, const Domain& domain) {
  Reader r;
  Scenario sc;
  if (!r.object(doc, "", {"format", "version", "domain", "case", "title", "category", "goals", "notes", "initial_readings", "steps"}))
    return LoadError{r.problems};
  if (auto f = r.string(doc, "", "format", true); f && *f != "d4gr-scenario")
    r.fail("/format", "must be \"d4gr-scenario\", not " + in_quotes(*f));
  if (const json* v = r.member(doc, "", "version", true)) {
    if (!v->is_number_integer()) r.fail("/version", "must be the integer 1, not " + type_name(*v));
    else if (v->get<std::int64_t>() != 1) r.fail("/version", "version " + v->dump() + " is not supported (only 1)");
  }
  if (auto dn = r.string(doc, "", "domain", true)) {
    sc.domain = *dn;
    if (*dn != domain.name) r.fail("/domain", "the scenario is for domain " + in_quotes(*dn) + ", not " + in_quotes(domain.name));
  }
  if (const json* c = r.member(doc, "", "case", true)) {
    if (!c->is_number_integer() || c->get<std::int64_t>() < 1 || c->get<std::int64_t>() > 1000000)
      r.fail("/case", "must be a positive integer, not " + c->dump());
    else
      sc.case_number = static_cast<int>(c->get<std::int64_t>());
  }
  if (auto t = r.string(doc, "", "title", false)) sc.title = *t;
  r.strings(doc, "", "notes", false);
  if (auto c = r.string(doc, "", "category", true)) {
    if (auto cat = category_from_string(*c)) sc.category = *cat;
    else
      r.fail("/category", "unknown category " + in_quotes(*c) +
                              " (single_goal_correct_steps, multiple_goals_correct_steps, single_goal_wrong_steps, "
                              "multiple_goals_wrong_steps)");
  }
  auto goal_list = [&](const json& owner, const std::string& path, bool required) {
    std::vector<MethodId> out;
    auto names = r.strings(owner, path, "goals", required);
    if (!names) return out;
    for (std::size_t k = 0; k < names->size(); ++k) {
      const std::string gpath = index_path(path + "/goals", k);
      auto m = domain.find_method((*names)[k]);
      if (!m && domain.find_step((*names)[k])) r.fail(gpath, in_quotes((*names)[k]) + " is a step, not a goal");
      else if (!m) r.fail(gpath, "unknown goal " + in_quotes((*names)[k]));
      else if (!domain.methods[static_cast<std::size_t>(*m)].goal) r.fail(gpath, in_quotes((*names)[k]) + " is not a goal");
      else if (std::find(out.begin(), out.end(), *m) != out.end()) r.fail(gpath, "goal " + in_quotes((*names)[k]) + " is listed twice");
      else out.push_back(*m);
    }
    return out;
  };
  // A sensor id that names an attribute with a sensor, or nullopt (and a problem).
  auto sensor = [&](const std::string& path, const std::string& id) -> std::optional<AttributeId> {
    auto a = domain.find_attribute(id);
    if (!a) r.fail(path, "unknown sensor " + in_quotes(id));
    else if (!domain.attributes[static_cast<std::size_t>(*a)].has_sensor) r.fail(path, in_quotes(id) + " has no sensor");
    else return a;
    return std::nullopt;
  };
  if (const json* init = r.member(doc, "", "initial_readings", false)) {
    if (!init->is_object()) {
      r.fail("/initial_readings", "must be an object of sensor id to value, not " + type_name(*init));
    } else {
      for (const auto& item : init->items()) {
        const std::string path = member_path("/initial_readings", item.key());
        const auto a = sensor(path, item.key());
        if (!a) continue;
        const auto& attr = domain.attributes[static_cast<std::size_t>(*a)];
        if (!item.value().is_string()) {
          r.fail(path, "must be a value name, not " + type_name(item.value()));
        } else if (auto v = attr.find_value(item.value().get<std::string>())) {
          sc.initial_readings.push_back({*a, *v});
        } else {
          r.fail(path, in_quotes(item.key()) + " has no value " + in_quotes(item.value().get<std::string>()));
        }
      }
    }
  }
  sc.goals = goal_list(doc, "", true);
  if (doc.contains("goals") && doc["goals"].is_array() && doc["goals"].empty())
    r.fail("/goals", "a scenario needs at least one true goal");
  if (const json* steps = r.array(doc, "", "steps", true)) {
    if (steps->empty()) r.fail("/steps", "a scenario needs at least one step");
    for (std::size_t t = 0; t < steps->size(); ++t) {
      const json& sj = (*steps)[t];
      const std::string path = index_path("/steps", t);
      ScenarioStep st;
      bool step_known = false;
      if (r.object(sj, path, {"step", "wrong", "goals", "next", "missed"})) {
        if (auto s = r.string(sj, path, "step", true)) {
          if (auto id = domain.find_step(*s)) {
            st.step = *id;
            step_known = true;
          } else {
            r.fail(path + "/step", "unknown step " + in_quotes(*s));
          }
        }
        if (const json* w = r.member(sj, path, "wrong", false)) {
          if (!w->is_boolean()) r.fail(path + "/wrong", "must be true or false, not " + type_name(*w));
          else st.wrong = w->get<bool>();
        }
        st.goals = goal_list(sj, path, false);
        if (auto next = r.strings(sj, path, "next", false)) {
          for (std::size_t k = 0; k < next->size(); ++k) {
            const std::string npath = index_path(path + "/next", k);
            auto id = domain.find_step((*next)[k]);
            if (!id) r.fail(npath, "unknown step " + in_quotes((*next)[k]));
            else if (std::find(st.next.begin(), st.next.end(), *id) != st.next.end())
              r.fail(npath, "step " + in_quotes((*next)[k]) + " is listed twice");
            else st.next.push_back(*id);
          }
        }
        // Missed updates must be effects of the step: nothing else is reported anyway.
        if (auto missed = r.strings(sj, path, "missed", false)) {
          for (std::size_t k = 0; k < missed->size(); ++k) {
            const std::string mpath = index_path(path + "/missed", k);
            const auto a = sensor(mpath, (*missed)[k]);
            if (!a || !step_known) continue;
            if (!domain.steps[static_cast<std::size_t>(st.step)].effect_on(*a))
              r.fail(mpath, "step " + in_quotes(domain.steps[static_cast<std::size_t>(st.step)].name) + " has no effect on " +
                                in_quotes((*missed)[k]));
            else if (std::find(st.missed.begin(), st.missed.end(), *a) != st.missed.end())
              r.fail(mpath, "sensor " + in_quotes((*missed)[k]) + " is listed twice");
            else st.missed.push_back(*a);
          }
        }
      }
      sc.steps.push_back(std::move(st));
    }
  }
  if (!r.problems.empty()) return LoadError{std::move(r.problems)};
  return sc;
}

}  // namespace

// ---------------------------------------------------------------------------

std::string LoadError::summary() const {
  auto one = [](const DomainProblem& p) { return p.path.empty() ? p.message : p.path + ": " + p.message; };
  if (problems.empty()) return "no problems";
  if (problems.size() == 1) return one(problems[0]);
  std::string out = std::to_string(problems.size()) + " problems: ";
  for (std::size_t i = 0; i < problems.size(); ++i) out += (i ? "; " : "") + one(problems[i]);
  return out;
}

DomainLoad parse_domain_document(const json& document) { return DomainBuilder().build(document); }

DomainLoad parse_domain(std::string_view json_text) {
  std::vector<DomainProblem> problems;
  auto doc = parse_text(json_text, problems);
  if (!doc) return LoadError{std::move(problems)};
  auto result = parse_domain_document(*doc);
  if (problems.empty()) return result;
  // Duplicate member names first, then whatever else the document has.
  if (auto* err = std::get_if<LoadError>(&result))
    problems.insert(problems.end(), err->problems.begin(), err->problems.end());
  return LoadError{std::move(problems)};
}

DomainLoad load_domain_file(const std::string& path) {
  auto text = read_file(path);
  if (!text) return LoadError{{{"", "cannot read the file " + path}}};
  return parse_domain(*text);
}

json domain_to_json(const Domain& d) {
  json doc = json::object();
  doc["format"] = "d4gr-domain";
  doc["version"] = 1;
  doc["name"] = d.name;
  doc["title"] = d.title;
  doc["notes"] = d.notes;
  doc["default_reliability"] = d.default_reliability;

  // Objects in order of first appearance, each with its attributes in id order.
  std::vector<std::pair<std::string, std::vector<std::size_t>>> groups;
  for (std::size_t a = 0; a < d.attributes.size(); ++a) {
    const auto& obj = d.attributes[a].object;
    auto it = std::find_if(groups.begin(), groups.end(), [&](const auto& g) { return g.first == obj; });
    if (it == groups.end()) groups.push_back({obj, {a}});
    else it->second.push_back(a);
  }
  json objects = json::array();
  for (const auto& [name, ids] : groups) {
    json attrs = json::array();
    for (auto a : ids) {
      const auto& attr = d.attributes[a];
      json belief = json::object();
      for (std::size_t v = 0; v < attr.values.size(); ++v)
        belief[attr.values[v]] = v < attr.initial_belief.size() ? attr.initial_belief[v] : 0.0;
      json aj = {{"name", attr.name}, {"values", attr.values}, {"belief", std::move(belief)},
                 {"true", attr.values.at(static_cast<std::size_t>(attr.initial_true))}};
      if (!attr.has_sensor) {
        aj["sensor"] = nullptr;
      } else {
        json sensor = json::object();
        if (attr.nominal_sensor) sensor["reliability"] = "nominal";
        else sensor["reliability"] = attr.fixed_reliability;
        if (attr.initial_reading != attr.initial_true)
          sensor["initial_reading"] = attr.values.at(static_cast<std::size_t>(attr.initial_reading));
        aj["sensor"] = std::move(sensor);
      }
      attrs.push_back(std::move(aj));
    }
    json oj = {{"name", name}};
    for (const auto& o : d.objects)
      if (o.name == name && !o.text.empty()) oj["text"] = o.text;
    oj["attributes"] = std::move(attrs);
    objects.push_back(std::move(oj));
  }
  doc["objects"] = std::move(objects);

  json steps = json::array();
  for (const auto& s : d.steps) {
    json effect = json::object();
    for (const auto& e : s.effect) {
      const auto& attr = d.attributes[static_cast<std::size_t>(e.attribute)];
      effect[attr.id] = attr.values[static_cast<std::size_t>(e.value)];
    }
    steps.push_back({{"name", s.name},
                     {"text", s.text},
                     {"precondition", conditions_json(d, s.precondition)},
                     {"effect", std::move(effect)}});
  }
  doc["steps"] = std::move(steps);

  json methods = json::array();
  for (const auto& m : d.methods) {
    json mj = {{"name", m.name}, {"text", m.text}, {"goal", m.goal}};
    if (m.goal || !m.start_steps.empty()) {
      json starts = json::array();
      for (auto s : m.start_steps) starts.push_back(d.steps[static_cast<std::size_t>(s)].name);
      mj["start_steps"] = std::move(starts);
    }
    json branches = json::array();
    for (const auto& b : m.branches) {
      json subtasks = json::array();
      for (const auto& sub : b.subtasks) {
        json sj = {{"task", d.task_name(sub.task)}};
        if (!sub.after.empty()) {
          json after = json::array();
          for (auto a : sub.after) after.push_back(d.task_name(b.subtasks[static_cast<std::size_t>(a)].task));
          sj["after"] = std::move(after);
        }
        subtasks.push_back(std::move(sj));
      }
      branches.push_back({{"precondition", conditions_json(d, b.precondition)}, {"subtasks", std::move(subtasks)}});
    }
    mj["branches"] = std::move(branches);
    methods.push_back(std::move(mj));
  }
  doc["methods"] = std::move(methods);
  return doc;
}

ScenarioLoad parse_scenario(std::string_view json_text, const Domain& domain) {
  std::vector<DomainProblem> problems;
  auto doc = parse_text(json_text, problems);
  if (!doc) return LoadError{std::move(problems)};
  auto result = build_scenario(*doc, domain);
  if (problems.empty()) return result;
  if (auto* err = std::get_if<LoadError>(&result))
    problems.insert(problems.end(), err->problems.begin(), err->problems.end());
  return LoadError{std::move(problems)};
}

ScenarioLoad load_scenario_file(const std::string& path, const Domain& domain) {
  auto text = read_file(path);
  if (!text) return LoadError{{{"", "cannot read the file " + path}}};
  return parse_scenario(*text, domain);
}

json scenario_to_json(const Scenario& sc, const Domain& d) {
  auto goal_names = [&](const std::vector<MethodId>& goals) {
    json out = json::array();
    for (auto g : goals) out.push_back(d.methods[static_cast<std::size_t>(g)].name);
    return out;
  };
  json steps = json::array();
  for (const auto& st : sc.steps) {
    json sj = {{"step", d.steps[static_cast<std::size_t>(st.step)].name}, {"goals", goal_names(st.goals)}};
    if (st.wrong) sj["wrong"] = true;
    json next = json::array();
    for (auto s : st.next) next.push_back(d.steps[static_cast<std::size_t>(s)].name);
    sj["next"] = std::move(next);
    if (!st.missed.empty()) {
      json missed = json::array();
      for (auto a : st.missed) missed.push_back(d.attributes[static_cast<std::size_t>(a)].id);
      sj["missed"] = std::move(missed);
    }
    steps.push_back(std::move(sj));
  }
  json doc = {{"format", "d4gr-scenario"}, {"version", 1},          {"domain", sc.domain},
              {"case", sc.case_number},    {"title", sc.title},     {"category", std::string(to_string(sc.category))},
              {"goals", goal_names(sc.goals)}, {"steps", std::move(steps)}};
  if (!sc.initial_readings.empty()) {
    json init = json::object();
    for (const auto& ir : sc.initial_readings) {
      const auto& attr = d.attributes[static_cast<std::size_t>(ir.attribute)];
      init[attr.id] = attr.values[static_cast<std::size_t>(ir.value)];
    }
    doc["initial_readings"] = std::move(init);
  }
  return doc;
}

std::vector<Scenario> load_scenario_dir(const std::string& dir, const Domain& domain) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return {};
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(dir, ec))
    if (entry.is_regular_file() && entry.path().extension() == ".json") files.push_back(entry.path());
  if (ec) throw ScenarioDirError(dir + ": " + ec.message());
  std::sort(files.begin(), files.end());
  std::vector<Scenario> out;
  std::vector<std::string> source;  // file of each scenario, for messages
  std::string errors;
  for (const auto& f : files) {
    auto loaded = load_scenario_file(f.string(), domain);
    if (auto* err = std::get_if<LoadError>(&loaded)) {
      errors += (errors.empty() ? "" : "\n") + f.string() + ": " + err->summary();
    } else {
      out.push_back(std::move(std::get<Scenario>(loaded)));
      source.push_back(f.string());
    }
  }
  std::vector<std::size_t> order(out.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return out[a].case_number < out[b].case_number; });
  for (std::size_t i = 1; i < order.size(); ++i)
    if (out[order[i]].case_number == out[order[i - 1]].case_number)
      errors += (errors.empty() ? "" : "\n") + source[order[i]] + ": case " + std::to_string(out[order[i]].case_number) +
                " is also defined by " + source[order[i - 1]];
  if (!errors.empty()) throw ScenarioDirError(errors);
  std::vector<Scenario> sorted;
  sorted.reserve(out.size());
  for (auto i : order) sorted.push_back(std::move(out[i]));
  return sorted;
}

}  // namespace d4gr::api
