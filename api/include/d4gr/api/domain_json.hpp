// d4gr/api/domain_json.hpp — reading and writing task domains and scenarios as JSON.
//
// The formats are `d4gr-domain` and `d4gr-scenario`, version 1
// (docs/domain-format.md). Loading checks every field and collects ALL
// problems, each with a JSON pointer into the document and a plain sentence;
// then it runs the engine's own model checks (d4gr::validate: recursion,
// ordering cycles, reachability, ...). A document with any problem yields a
// LoadError and nothing else: a half-loaded domain is never returned.
//
// The engine never sees JSON; this is the only place that maps between the
// two.
#pragma once

#include <memory>
#include <stdexcept>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include <nlohmann/json.hpp>

#include "d4gr/domain.hpp"
#include "d4gr/scenario.hpp"

namespace d4gr::api {

// Every problem found in one document. `path` is a JSON pointer ("" = the
// whole document, e.g. for malformed JSON).
struct LoadError {
  std::vector<d4gr::DomainProblem> problems;
  // One line: "<path>: <message>" for one problem, "N problems: a; b; ..." for
  // several.
  std::string summary() const;
};

using DomainLoad = std::variant<std::shared_ptr<const d4gr::Domain>, LoadError>;
using ScenarioLoad = std::variant<d4gr::Scenario, LoadError>;

// Parses and checks a `d4gr-domain` document.
DomainLoad parse_domain(std::string_view json_text);
// The same for a document that is already parsed (e.g. a request body).
// Duplicate member names cannot be detected here (the parser kept one).
DomainLoad parse_domain_document(const nlohmann::json& document);
// Reads a file and parses it; an unreadable file is one problem at path "".
DomainLoad load_domain_file(const std::string& path);

// The domain back in the same format (parse_domain(domain_to_json(d)) gives
// an equal domain). Objects are rebuilt from the attributes' object names, in
// order of first appearance; the model keeps no object texts, so none are
// written.
nlohmann::json domain_to_json(const d4gr::Domain& domain);

// Parses and checks a `d4gr-scenario` document against the domain it names.
ScenarioLoad parse_scenario(std::string_view json_text, const d4gr::Domain& domain);
ScenarioLoad load_scenario_file(const std::string& path, const d4gr::Domain& domain);
nlohmann::json scenario_to_json(const d4gr::Scenario& scenario, const d4gr::Domain& domain);

// Thrown by load_scenario_dir; what() names every failing file and problem.
class ScenarioDirError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Every `*.json` file of `dir`, sorted by case number. A missing directory
// gives an empty list; any file that does not load, or two files with the same
// case number, throw ScenarioDirError (nothing is returned half-loaded).
std::vector<d4gr::Scenario> load_scenario_dir(const std::string& dir, const d4gr::Domain& domain);

}  // namespace d4gr::api
