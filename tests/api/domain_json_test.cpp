// Loading, checking and writing domain and scenario documents.
#include "d4gr/api/domain_json.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <functional>
#include <numeric>
#include <random>
#include <string>

namespace d4gr::api {
namespace {

using nlohmann::json;

const std::string kDomains = std::string(D4GR_SOURCE_DIR) + "/domains/";

std::shared_ptr<const Domain> load_shipped(const std::string& name) {
  auto loaded = load_domain_file(kDomains + name + ".json");
  if (auto* err = std::get_if<LoadError>(&loaded)) {
    ADD_FAILURE() << name << ": " << err->summary();
    return nullptr;
  }
  return std::get<std::shared_ptr<const Domain>>(loaded);
}

int sensor_count(const Domain& d, bool fixed_only = false) {
  return static_cast<int>(std::count_if(d.attributes.begin(), d.attributes.end(), [&](const Attribute& a) {
    return a.has_sensor && (!fixed_only || !a.nominal_sensor);
  }));
}

int object_count(const Domain& d) {
  std::vector<std::string> objects;
  for (const auto& a : d.attributes)
    if (std::find(objects.begin(), objects.end(), a.object) == objects.end()) objects.push_back(a.object);
  return static_cast<int>(objects.size());
}

std::vector<std::string> goal_names(const Domain& d) {
  std::vector<std::string> out;
  for (auto g : d.goals) out.push_back(d.methods[static_cast<std::size_t>(g)].name);
  return out;
}

const Attribute& attribute(const Domain& d, const std::string& id) {
  auto a = d.find_attribute(id);
  EXPECT_TRUE(a.has_value()) << id;
  return d.attributes.at(static_cast<std::size_t>(a.value_or(0)));
}

// ---------------------------------------------------------------------------
// The shipped domains

TEST(ShippedDomains, KitchenLoadsWithExpectedCounts) {
  auto d = load_shipped("kitchen");
  ASSERT_TRUE(d);
  EXPECT_EQ(d->name, "kitchen");
  EXPECT_EQ(object_count(*d), 7);
  EXPECT_EQ(d->attributes.size(), 18u);
  EXPECT_EQ(sensor_count(*d), 18);
  EXPECT_EQ(sensor_count(*d, true), 6);
  EXPECT_EQ(d->steps.size(), 17u);
  EXPECT_EQ(d->methods.size(), 11u);
  EXPECT_EQ(goal_names(*d), (std::vector<std::string>{"wash_hand", "make_tea", "make_coffee"}));
  EXPECT_DOUBLE_EQ(d->default_reliability, 0.9);
  EXPECT_EQ(d->value_count, 32);
  EXPECT_FALSE(d->notes.empty());

  // B12: the faucet sensor starts at the true value ("off"), not "on".
  const auto& faucet = attribute(*d, "faucet_1.state");
  EXPECT_EQ(faucet.values[static_cast<std::size_t>(faucet.initial_true)], "off");
  EXPECT_EQ(faucet.initial_reading, faucet.initial_true);
  EXPECT_TRUE(faucet.nominal_sensor);
  const auto& ability = attribute(*d, "person_1.ability");
  EXPECT_EQ(ability.values, std::vector<std::string>{"able"});
  EXPECT_FALSE(ability.nominal_sensor);
  EXPECT_DOUBLE_EQ(ability.fixed_reliability, 1.0);

  // Parents come from the method trees (the source's grandparent quirk is gone).
  auto tea_box = d->find_task("open_tea_box_1");
  ASSERT_TRUE(tea_box);
  ASSERT_EQ(d->parents[static_cast<std::size_t>(*tea_box)].size(), 1u);
  EXPECT_EQ(d->methods[static_cast<std::size_t>(d->parents[static_cast<std::size_t>(*tea_box)][0])].name, "add_tea");

  // F's wash_hand: dry_hand after turn_off_faucet_1.
  const auto& wash = d->methods[static_cast<std::size_t>(*d->find_method("wash_hand"))];
  const auto& b = wash.branches.at(0);
  auto dry = b.slot_of(*d->find_task("dry_hand"));
  auto off = b.slot_of(*d->find_task("turn_off_faucet_1"));
  ASSERT_TRUE(dry && off);
  EXPECT_EQ(b.subtasks[static_cast<std::size_t>(*dry)].after, std::vector<std::int32_t>{*off});
  // prepare_hot_water has two branches.
  EXPECT_EQ(d->methods[static_cast<std::size_t>(*d->find_method("prepare_hot_water"))].branches.size(), 2u);
}

TEST(ShippedDomains, BlocksLoadsWithExpectedCounts) {
  auto d = load_shipped("blocks");
  ASSERT_TRUE(d);
  EXPECT_EQ(object_count(*d), 14);
  EXPECT_EQ(d->attributes.size(), 93u);
  EXPECT_EQ(sensor_count(*d), 91);
  EXPECT_EQ(sensor_count(*d, true), 0);
  EXPECT_EQ(d->steps.size(), 26u);
  EXPECT_EQ(d->methods.size(), 20u);
  EXPECT_EQ(goal_names(*d), (std::vector<std::string>{"stack_word_ROTE", "stack_word_TONE", "stack_word_CAPSTONE",
                                                      "stack_word_TUNE", "stack_word_HAWK"}));
  EXPECT_EQ(d->value_count, 186);
  EXPECT_FALSE(attribute(*d, "blockR.on_top_blockU").has_sensor);
  EXPECT_FALSE(attribute(*d, "blockA.on_top_blockP").has_sensor);
  EXPECT_FALSE(d->find_attribute("blockT.on_top_blockC"));
  EXPECT_TRUE(d->find_attribute("blockT.on_top_blockS"));
  const auto& on_table = attribute(*d, "blockT.on_table");
  EXPECT_EQ(on_table.initial_belief, (std::vector<double>{0.999, 0.001}));
  // stack_word_NE is shared by three words.
  EXPECT_EQ(d->parents[static_cast<std::size_t>(*d->find_task("stack_word_NE"))].size(), 3u);
}

TEST(ShippedDomains, WangKitchenLoadsWithItsOwnOrdering) {
  auto d = load_shipped("wang2017-kitchen");
  ASSERT_TRUE(d);
  EXPECT_EQ(object_count(*d), 7);
  EXPECT_EQ(d->attributes.size(), 18u);
  EXPECT_EQ(sensor_count(*d), 18);
  EXPECT_EQ(d->steps.size(), 17u);
  EXPECT_EQ(d->methods.size(), 11u);
  EXPECT_EQ(d->goals.size(), 3u);
  EXPECT_EQ(attribute(*d, "kettle_1.water_hot").initial_belief, (std::vector<double>{0.001, 0.999}));
  const auto& wash = d->methods[static_cast<std::size_t>(*d->find_method("wash_hand"))];
  const auto& b = wash.branches.at(0);
  auto dry = b.slot_of(*d->find_task("dry_hand"));
  auto clean = b.slot_of(*d->find_task("clean_hand"));
  ASSERT_TRUE(dry && clean);
  EXPECT_EQ(b.subtasks[static_cast<std::size_t>(*dry)].after, std::vector<std::int32_t>{*clean});
}

// ---------------------------------------------------------------------------
// Round trip

void expect_conditions_eq(const std::vector<Condition>& a, const std::vector<Condition>& b, const std::string& where) {
  ASSERT_EQ(a.size(), b.size()) << where;
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].attribute, b[i].attribute) << where;
    EXPECT_EQ(a[i].allowed, b[i].allowed) << where;
  }
}

void expect_domains_eq(const Domain& a, const Domain& b) {
  EXPECT_EQ(a.name, b.name);
  EXPECT_EQ(a.title, b.title);
  EXPECT_EQ(a.format_version, b.format_version);
  EXPECT_EQ(a.notes, b.notes);
  EXPECT_EQ(a.default_reliability, b.default_reliability);
  ASSERT_EQ(a.attributes.size(), b.attributes.size());
  for (std::size_t i = 0; i < a.attributes.size(); ++i) {
    const auto &x = a.attributes[i], &y = b.attributes[i];
    EXPECT_EQ(x.object, y.object);
    EXPECT_EQ(x.name, y.name);
    EXPECT_EQ(x.id, y.id);
    EXPECT_EQ(x.values, y.values);
    EXPECT_EQ(x.initial_belief, y.initial_belief) << x.id;
    EXPECT_EQ(x.initial_true, y.initial_true);
    EXPECT_EQ(x.has_sensor, y.has_sensor);
    if (x.has_sensor) {
      EXPECT_EQ(x.nominal_sensor, y.nominal_sensor);
      if (!x.nominal_sensor) {
        EXPECT_EQ(x.fixed_reliability, y.fixed_reliability);
      }
      EXPECT_EQ(x.initial_reading, y.initial_reading);
    }
  }
  ASSERT_EQ(a.steps.size(), b.steps.size());
  for (std::size_t i = 0; i < a.steps.size(); ++i) {
    const auto &x = a.steps[i], &y = b.steps[i];
    EXPECT_EQ(x.name, y.name);
    EXPECT_EQ(x.text, y.text);
    expect_conditions_eq(x.precondition, y.precondition, x.name);
    ASSERT_EQ(x.effect.size(), y.effect.size());
    for (std::size_t k = 0; k < x.effect.size(); ++k) {
      EXPECT_EQ(x.effect[k].attribute, y.effect[k].attribute);
      EXPECT_EQ(x.effect[k].value, y.effect[k].value);
    }
  }
  ASSERT_EQ(a.methods.size(), b.methods.size());
  for (std::size_t i = 0; i < a.methods.size(); ++i) {
    const auto &x = a.methods[i], &y = b.methods[i];
    EXPECT_EQ(x.name, y.name);
    EXPECT_EQ(x.text, y.text);
    EXPECT_EQ(x.goal, y.goal);
    EXPECT_EQ(x.start_steps, y.start_steps);
    ASSERT_EQ(x.branches.size(), y.branches.size());
    for (std::size_t k = 0; k < x.branches.size(); ++k) {
      expect_conditions_eq(x.branches[k].precondition, y.branches[k].precondition, x.name);
      ASSERT_EQ(x.branches[k].subtasks.size(), y.branches[k].subtasks.size());
      for (std::size_t s = 0; s < x.branches[k].subtasks.size(); ++s) {
        EXPECT_EQ(x.branches[k].subtasks[s].task, y.branches[k].subtasks[s].task);
        EXPECT_EQ(x.branches[k].subtasks[s].after, y.branches[k].subtasks[s].after);
        EXPECT_EQ(x.branches[k].subtasks[s].before, y.branches[k].subtasks[s].before);
      }
    }
  }
  EXPECT_EQ(a.goals, b.goals);
  EXPECT_EQ(a.parents, b.parents);
  EXPECT_EQ(a.value_offset, b.value_offset);
  EXPECT_EQ(a.value_count, b.value_count);
}

class RoundTrip : public ::testing::TestWithParam<std::string> {};

TEST_P(RoundTrip, ParseOfWrittenDomainIsEqual) {
  auto d = load_shipped(GetParam());
  ASSERT_TRUE(d);
  const json written = domain_to_json(*d);
  auto again = parse_domain_document(written);
  ASSERT_TRUE(std::holds_alternative<std::shared_ptr<const Domain>>(again))
      << std::get<LoadError>(again).summary();
  const auto& d2 = *std::get<std::shared_ptr<const Domain>>(again);
  expect_domains_eq(*d, d2);
  EXPECT_EQ(domain_to_json(d2), written);
  // And through text.
  auto from_text = parse_domain(written.dump(2));
  ASSERT_TRUE(std::holds_alternative<std::shared_ptr<const Domain>>(from_text));
  expect_domains_eq(*d, *std::get<std::shared_ptr<const Domain>>(from_text));
}

INSTANTIATE_TEST_SUITE_P(Shipped, RoundTrip, ::testing::Values("kitchen", "blocks", "wang2017-kitchen"),
                         [](const auto& info) {
                           std::string n = info.param;
                           std::replace(n.begin(), n.end(), '-', '_');
                           return n;
                         });

// ---------------------------------------------------------------------------
// Error classes, on a small valid domain mutated one way at a time

json base_domain() {
  return json::parse(R"({
    "format": "d4gr-domain", "version": 1, "name": "light", "title": "a light",
    "default_reliability": 0.9,
    "objects": [
      {"name": "light_1", "text": "the light", "attributes": [
        {"name": "state", "values": ["on", "off"], "belief": {"on": 0.1, "off": 0.9}, "true": "off",
         "sensor": {"reliability": "nominal"}},
        {"name": "colour", "values": ["white"], "belief": {"white": 1.0}, "true": "white",
         "sensor": {"reliability": 1.0}}
      ]}
    ],
    "steps": [
      {"name": "turn_on", "text": "turn on the light", "precondition": {"light_1.state": "off"},
       "effect": {"light_1.state": "on"}},
      {"name": "turn_off", "text": "turn off the light", "precondition": {"light_1.state": ["on"]},
       "effect": {"light_1.state": "off"}}
    ],
    "methods": [
      {"name": "flash", "text": "flash the light", "goal": true, "start_steps": ["turn_on"],
       "branches": [{"precondition": {"light_1.state": "off"},
                     "subtasks": [{"task": "turn_on"}, {"task": "turn_off", "after": ["turn_on"]}]}]}
    ]
  })");
}

// The problems of a document that must not load.
std::vector<DomainProblem> problems_of(const json& doc) {
  auto r = parse_domain(doc.dump());
  if (!std::holds_alternative<LoadError>(r)) {
    ADD_FAILURE() << "expected the document to be refused";
    return {};
  }
  return std::get<LoadError>(r).problems;
}

::testing::AssertionResult has_problem(const std::vector<DomainProblem>& problems, const std::string& path,
                                       const std::string& fragment = "") {
  for (const auto& p : problems)
    if (p.path == path && p.message.find(fragment) != std::string::npos) return ::testing::AssertionSuccess();
  auto f = ::testing::AssertionFailure() << "no problem at " << path << " mentioning \"" << fragment << "\"; got:";
  for (const auto& p : problems) f << "\n  " << p.path << ": " << p.message;
  return f;
}

TEST(DomainErrors, BaseDomainLoads) {
  auto r = parse_domain(base_domain().dump());
  ASSERT_TRUE(std::holds_alternative<std::shared_ptr<const Domain>>(r)) << std::get<LoadError>(r).summary();
  const auto& d = *std::get<std::shared_ptr<const Domain>>(r);
  EXPECT_EQ(d.attributes.size(), 2u);
  EXPECT_EQ(d.steps[1].precondition.at(0).allowed, std::vector<ValueId>{0});
  EXPECT_EQ(d.methods[0].branches[0].subtasks[0].before, std::vector<std::int32_t>{1});
  EXPECT_EQ(d.goals, std::vector<MethodId>{0});
}

TEST(DomainErrors, UnknownObject) {
  auto doc = base_domain();
  doc["steps"][0]["precondition"] = {{"lamp_1.state", "off"}};
  EXPECT_TRUE(has_problem(problems_of(doc), "/steps/0/precondition/lamp_1.state", "unknown object \"lamp_1\""));
}

TEST(DomainErrors, UnknownAttribute) {
  auto doc = base_domain();
  doc["methods"][0]["branches"][0]["precondition"] = {{"light_1.brightness", "off"}};
  EXPECT_TRUE(has_problem(problems_of(doc), "/methods/0/branches/0/precondition/light_1.brightness",
                          "has no attribute \"brightness\""));
}

TEST(DomainErrors, NotASensorId) {
  auto doc = base_domain();
  doc["steps"][0]["effect"] = {{"state", "on"}};
  EXPECT_TRUE(has_problem(problems_of(doc), "/steps/0/effect/state", "not a sensor id"));
}

TEST(DomainErrors, UnknownValue) {
  auto doc = base_domain();
  doc["steps"][0]["effect"]["light_1.state"] = "blinking";
  EXPECT_TRUE(has_problem(problems_of(doc), "/steps/0/effect/light_1.state", "unknown value \"blinking\""));
  doc = base_domain();
  doc["steps"][1]["precondition"]["light_1.state"] = {"on", "dim"};
  EXPECT_TRUE(has_problem(problems_of(doc), "/steps/1/precondition/light_1.state/1", "unknown value \"dim\""));
  doc = base_domain();
  doc["objects"][0]["attributes"][0]["true"] = "broken";
  EXPECT_TRUE(has_problem(problems_of(doc), "/objects/0/attributes/0/true", "unknown value"));
  doc = base_domain();
  doc["objects"][0]["attributes"][0]["belief"] = {{"on", 0.1}, {"off", 0.8}, {"dim", 0.1}};
  EXPECT_TRUE(has_problem(problems_of(doc), "/objects/0/attributes/0/belief/dim", "unknown value"));
}

TEST(DomainErrors, UnknownStepInSubtasks) {
  auto doc = base_domain();
  doc["methods"][0]["branches"][0]["subtasks"][1]["task"] = "turn_of";
  auto problems = problems_of(doc);
  EXPECT_TRUE(has_problem(problems, "/methods/0/branches/0/subtasks/1/task", "unknown task \"turn_of\""));
  // ... and the `after` that named it still resolves to the sibling that exists.
  EXPECT_EQ(problems.size(), 1u);
}

TEST(DomainErrors, UnknownStartStep) {
  auto doc = base_domain();
  doc["methods"][0]["start_steps"] = {"switch_on"};
  EXPECT_TRUE(has_problem(problems_of(doc), "/methods/0/start_steps/0", "unknown step"));
}

TEST(DomainErrors, SelfRecursionThroughSubtasks) {
  auto doc = base_domain();
  doc["methods"][0]["branches"][0]["subtasks"][1] = {{"task", "repeat"}, {"after", {"turn_on"}}};
  doc["methods"].push_back(json::parse(R"({"name": "repeat", "text": "repeat it", "branches": [
      {"subtasks": [{"task": "turn_off"}, {"task": "repeat", "after": ["turn_off"]}]}]})"));
  EXPECT_TRUE(has_problem(problems_of(doc), "/methods/1", "refers to itself"));
}

TEST(DomainErrors, OrderingCycle) {
  auto doc = base_domain();
  doc["methods"][0]["branches"][0]["subtasks"][0]["after"] = {"turn_off"};
  EXPECT_TRUE(has_problem(problems_of(doc), "/methods/0/branches/0/subtasks", "cycle"));
}

TEST(DomainErrors, AfterNamesNonSibling) {
  auto doc = base_domain();
  doc["methods"][0]["branches"][0]["subtasks"][1]["after"] = {"flash"};
  EXPECT_TRUE(has_problem(problems_of(doc), "/methods/0/branches/0/subtasks/1/after/0", "not a sibling"));
  doc["methods"][0]["branches"][0]["subtasks"][1]["after"] = {"turn_off"};
  EXPECT_TRUE(has_problem(problems_of(doc), "/methods/0/branches/0/subtasks/1/after/0", "itself"));
}

TEST(DomainErrors, ProbabilityOutsideUnitInterval) {
  auto doc = base_domain();
  doc["objects"][0]["attributes"][0]["belief"] = {{"on", 1.5}, {"off", -0.5}};
  auto problems = problems_of(doc);
  EXPECT_TRUE(has_problem(problems, "/objects/0/attributes/0/belief/on", "outside [0, 1]"));
  EXPECT_TRUE(has_problem(problems, "/objects/0/attributes/0/belief/off", "outside [0, 1]"));
}

TEST(DomainErrors, BeliefNotSummingToOne) {
  auto doc = base_domain();
  doc["objects"][0]["attributes"][0]["belief"] = {{"on", 0.1}, {"off", 0.8}};
  auto problems = problems_of(doc);
  EXPECT_TRUE(has_problem(problems, "/objects/0/attributes/0/belief", "sums to 0.9"));
  EXPECT_EQ(problems.size(), 1u);  // the engine's own check is not repeated
  // Within 1e-6 is fine; an omitted value has probability 0.
  doc["objects"][0]["attributes"][0]["belief"] = {{"on", 0.1}, {"off", 0.9000004}};
  EXPECT_TRUE(std::holds_alternative<std::shared_ptr<const Domain>>(parse_domain(doc.dump())));
  doc["objects"][0]["attributes"][0]["belief"] = {{"off", 1.0}};
  EXPECT_TRUE(std::holds_alternative<std::shared_ptr<const Domain>>(parse_domain(doc.dump())));
}

TEST(DomainErrors, ReliabilityOutsideRange) {
  auto doc = base_domain();
  doc["objects"][0]["attributes"][1]["sensor"]["reliability"] = 0.3;
  EXPECT_TRUE(has_problem(problems_of(doc), "/objects/0/attributes/1/sensor/reliability", "outside [0.5, 1]"));
  doc["objects"][0]["attributes"][1]["sensor"]["reliability"] = "perfect";
  EXPECT_TRUE(has_problem(problems_of(doc), "/objects/0/attributes/1/sensor/reliability", "\"nominal\""));
  doc = base_domain();
  doc["default_reliability"] = 0.4;
  EXPECT_TRUE(has_problem(problems_of(doc), "/default_reliability", "(0.5, 1]"));
}

TEST(DomainErrors, GoalWithNoBranches) {
  auto doc = base_domain();
  doc["methods"][0]["branches"] = json::array();
  auto problems = problems_of(doc);
  EXPECT_TRUE(has_problem(problems, "/methods/0/branches", "no branch"));
  EXPECT_EQ(std::count_if(problems.begin(), problems.end(),
                          [](const DomainProblem& p) { return p.path == "/methods/0/branches"; }),
            1);
}

TEST(DomainErrors, GoalStartStepRules) {
  auto doc = base_domain();
  doc["methods"][0].erase("start_steps");
  EXPECT_TRUE(has_problem(problems_of(doc), "/methods/0/start_steps", "start step"));
  doc = base_domain();
  doc["methods"][0]["goal"] = false;
  EXPECT_TRUE(has_problem(problems_of(doc), "/methods/0/start_steps", "not a goal"));
}

TEST(DomainErrors, UnreachableMethod) {
  auto doc = base_domain();
  doc["methods"].push_back(
      json::parse(R"({"name": "spare", "text": "spare", "branches": [{"subtasks": [{"task": "turn_on"}]}]})"));
  EXPECT_TRUE(has_problem(problems_of(doc), "/methods/1", "not reachable"));
}

TEST(DomainErrors, MalformedJson) {
  auto r = parse_domain(R"({"format": "d4gr-domain", "version": 1,, })");
  ASSERT_TRUE(std::holds_alternative<LoadError>(r));
  const auto& problems = std::get<LoadError>(r).problems;
  ASSERT_EQ(problems.size(), 1u);
  EXPECT_EQ(problems[0].path, "");
  EXPECT_NE(problems[0].message.find("malformed JSON"), std::string::npos);
  EXPECT_NE(problems[0].message.find("line 1"), std::string::npos);
  EXPECT_TRUE(std::holds_alternative<LoadError>(parse_domain("")));
}

TEST(DomainErrors, WrongTypes) {
  auto doc = base_domain();
  doc["objects"][0]["attributes"][0]["values"] = "on";
  EXPECT_TRUE(has_problem(problems_of(doc), "/objects/0/attributes/0/values", "must be an array, not a string"));
  doc = base_domain();
  doc["steps"][0]["name"] = 7;
  EXPECT_TRUE(has_problem(problems_of(doc), "/steps/0/name", "must be a string, not a number"));
  doc = base_domain();
  doc["methods"][0]["goal"] = "yes";
  EXPECT_TRUE(has_problem(problems_of(doc), "/methods/0/goal", "true or false"));
  doc = base_domain();
  doc["steps"][0]["effect"]["light_1.state"] = {"on"};
  EXPECT_TRUE(has_problem(problems_of(doc), "/steps/0/effect/light_1.state", "a string"));
  EXPECT_TRUE(has_problem(problems_of(json::array()), "", "must be an object"));
}

TEST(DomainErrors, FormatVersionAndMembers) {
  auto doc = base_domain();
  doc["format"] = "d4gr-scenario";
  doc["version"] = 2;
  doc["colour"] = "blue";
  doc.erase("steps");
  auto problems = problems_of(doc);
  EXPECT_TRUE(has_problem(problems, "/format", "d4gr-domain"));
  EXPECT_TRUE(has_problem(problems, "/version", "not supported"));
  EXPECT_TRUE(has_problem(problems, "/colour", "unknown member"));
  EXPECT_TRUE(has_problem(problems, "/steps", "missing"));
  doc = base_domain();
  doc["name"] = "Light Domain";
  EXPECT_TRUE(has_problem(problems_of(doc), "/name", "not a domain name"));
}

TEST(DomainErrors, Duplicates) {
  auto doc = base_domain();
  doc["steps"][1]["name"] = "turn_on";
  EXPECT_TRUE(has_problem(problems_of(doc), "/steps/1/name", "duplicate step name"));
  doc = base_domain();
  doc["methods"][0]["name"] = "turn_off";
  EXPECT_TRUE(has_problem(problems_of(doc), "/methods/0/name", "already used by a step"));
  doc = base_domain();
  doc["objects"][0]["attributes"][1]["name"] = "state";
  EXPECT_TRUE(has_problem(problems_of(doc), "/objects/0/attributes/1/name", "duplicate attribute"));
  doc = base_domain();
  doc["objects"].push_back(doc["objects"][0]);
  EXPECT_TRUE(has_problem(problems_of(doc), "/objects/1/name", "duplicate object"));
  doc = base_domain();
  doc["objects"][0]["attributes"][0]["values"] = {"on", "off", "on"};
  EXPECT_TRUE(has_problem(problems_of(doc), "/objects/0/attributes/0/values/2", "duplicate value"));
  doc = base_domain();
  doc["methods"][0]["branches"][0]["subtasks"].push_back({{"task", "turn_on"}});
  EXPECT_TRUE(has_problem(problems_of(doc), "/methods/0/branches/0/subtasks/2/task", "twice"));
  // A member name repeated in the text (the parser alone would keep the last).
  auto r = parse_domain(R"({"format": "d4gr-domain", "format": "d4gr-domain"})");
  ASSERT_TRUE(std::holds_alternative<LoadError>(r));
  EXPECT_TRUE(has_problem(std::get<LoadError>(r).problems, "/format", "more than once"));
  std::string text = base_domain().dump();
  const std::string from = R"("effect":{"light_1.state":"on"})";
  auto at = text.find(from);
  ASSERT_NE(at, std::string::npos);
  text.replace(at, from.size(), R"("effect":{"light_1.state":"on","light_1.state":"off"})");
  r = parse_domain(text);
  ASSERT_TRUE(std::holds_alternative<LoadError>(r));
  EXPECT_TRUE(has_problem(std::get<LoadError>(r).problems, "/steps/0/effect/light_1.state", "more than once"));
}

TEST(DomainErrors, AllProblemsAreCollected) {
  auto doc = base_domain();
  doc["steps"][0]["precondition"] = {{"lamp_1.state", "off"}};
  doc["steps"][1]["effect"]["light_1.colour"] = "red";
  doc["objects"][0]["attributes"][0]["belief"]["on"] = 0.5;
  doc["methods"][0]["branches"][0]["subtasks"][1]["task"] = "nothing";
  auto problems = problems_of(doc);
  EXPECT_TRUE(has_problem(problems, "/steps/0/precondition/lamp_1.state"));
  EXPECT_TRUE(has_problem(problems, "/steps/1/effect/light_1.colour"));
  EXPECT_TRUE(has_problem(problems, "/objects/0/attributes/0/belief"));
  EXPECT_TRUE(has_problem(problems, "/methods/0/branches/0/subtasks/1/task"));
  EXPECT_EQ(problems.size(), 4u);
  LoadError e{problems};
  EXPECT_EQ(e.summary().rfind("4 problems: /objects/0/attributes/0/belief: the belief of light_1.state sums to 1.4", 0), 0u)
      << e.summary();
}

TEST(DomainErrors, UnreadableFile) {
  auto r = load_domain_file(kDomains + "no-such-domain.json");
  ASSERT_TRUE(std::holds_alternative<LoadError>(r));
  EXPECT_EQ(std::get<LoadError>(r).problems.at(0).path, "");
}

// ---------------------------------------------------------------------------
// Scenarios

struct ShippedScenarios {
  std::string domain;
  std::size_t count;
};

class Scenarios : public ::testing::TestWithParam<ShippedScenarios> {};

TEST_P(Scenarios, EveryShippedScenarioLoads) {
  const auto& param = GetParam();
  auto d = load_shipped(param.domain);
  ASSERT_TRUE(d);
  std::vector<Scenario> scenarios;
  try {
    scenarios = load_scenario_dir(kDomains + "scenarios/" + param.domain, *d);
  } catch (const ScenarioDirError& e) {
    FAIL() << e.what();
  }
  ASSERT_EQ(scenarios.size(), param.count);
  for (std::size_t i = 0; i < scenarios.size(); ++i) {
    const auto& sc = scenarios[i];
    EXPECT_EQ(sc.case_number, static_cast<int>(i + 1));  // sorted, 1..N
    EXPECT_EQ(sc.domain, d->name);
    EXPECT_FALSE(sc.title.empty());
    ASSERT_FALSE(sc.goals.empty());
    for (auto g : sc.goals) EXPECT_TRUE(d->methods.at(static_cast<std::size_t>(g)).goal);
    ASSERT_FALSE(sc.steps.empty());
    for (std::size_t t = 0; t < sc.steps.size(); ++t) {
      const auto& st = sc.steps[t];
      EXPECT_GE(st.step, 0);
      EXPECT_LT(st.step, d->step_count());
      for (auto n : st.next) EXPECT_LT(n, d->step_count());
      for (auto g : st.goals) EXPECT_TRUE(d->methods.at(static_cast<std::size_t>(g)).goal);
      // Only the last step has no expected next step.
      EXPECT_EQ(st.next.empty(), t + 1 == sc.steps.size()) << "case " << sc.case_number << " step " << t;
    }
    const bool any_wrong = std::any_of(sc.steps.begin(), sc.steps.end(), [](const auto& s) { return s.wrong; });
    const bool wrong_category =
        sc.category == Category::single_goal_wrong_steps || sc.category == Category::multiple_goals_wrong_steps;
    EXPECT_EQ(any_wrong, wrong_category) << "case " << sc.case_number;
    const bool multi = sc.category == Category::multiple_goals_correct_steps ||
                       sc.category == Category::multiple_goals_wrong_steps;
    EXPECT_EQ(sc.goals.size() > 1, multi) << "case " << sc.case_number;

    // Writing and reading back gives the same scenario.
    auto again = parse_scenario(scenario_to_json(sc, *d).dump(), *d);
    ASSERT_TRUE(std::holds_alternative<Scenario>(again)) << std::get<LoadError>(again).summary();
    const auto& sc2 = std::get<Scenario>(again);
    EXPECT_EQ(sc2.case_number, sc.case_number);
    EXPECT_EQ(sc2.category, sc.category);
    EXPECT_EQ(sc2.goals, sc.goals);
    ASSERT_EQ(sc2.steps.size(), sc.steps.size());
    for (std::size_t t = 0; t < sc.steps.size(); ++t) {
      EXPECT_EQ(sc2.steps[t].step, sc.steps[t].step);
      EXPECT_EQ(sc2.steps[t].wrong, sc.steps[t].wrong);
      EXPECT_EQ(sc2.steps[t].goals, sc.steps[t].goals);
      EXPECT_EQ(sc2.steps[t].next, sc.steps[t].next);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Shipped, Scenarios,
                         ::testing::Values(ShippedScenarios{"kitchen", 15}, ShippedScenarios{"blocks", 30},
                                           ShippedScenarios{"wang2017-kitchen", 12}),
                         [](const auto& info) {
                           std::string n = info.param.domain;
                           std::replace(n.begin(), n.end(), '-', '_');
                           return n;
                         });

std::vector<int> wrong_indices(const Scenario& sc) {
  std::vector<int> out;
  for (std::size_t t = 0; t < sc.steps.size(); ++t)
    if (sc.steps[t].wrong) out.push_back(static_cast<int>(t));
  return out;
}

TEST(ScenarioContent, KitchenWrongStepsAndLabels) {
  auto d = load_shipped("kitchen");
  ASSERT_TRUE(d);
  auto scenarios = load_scenario_dir(kDomains + "scenarios/kitchen", *d);
  ASSERT_EQ(scenarios.size(), 15u);
  const auto& c7 = scenarios[6];
  ASSERT_EQ(c7.case_number, 7);
  EXPECT_EQ(wrong_indices(c7), std::vector<int>{2});
  EXPECT_EQ(d->steps[static_cast<std::size_t>(c7.steps[2].step)].name, "turn_off_faucet_1");
  // After the premature turn_off the plan expects the faucet on again.
  EXPECT_EQ(c7.steps[2].next, std::vector<StepId>{*d->find_step("turn_on_faucet_1")});
  EXPECT_EQ(wrong_indices(scenarios[11]), (std::vector<int>{5, 8, 10}));  // Case 12 (D6 fix)
  EXPECT_EQ(wrong_indices(scenarios[9]), (std::vector<int>{1, 9, 10}));   // Case 10
  EXPECT_EQ(wrong_indices(scenarios[12]), (std::vector<int>{3, 4, 5}));   // Case 13
  // Step 0: undetermined goal, both use_soap and add_water_kettle_1 accepted.
  const auto& c1 = scenarios[0];
  EXPECT_TRUE(c1.steps[0].goals.empty());
  EXPECT_EQ(c1.steps[0].next, (std::vector<StepId>{*d->find_step("use_soap"), *d->find_step("add_water_kettle_1")}));
  // Case 2 after get_cup_1 (label -1: tea or coffee).
  const auto& c2 = scenarios[1];
  EXPECT_EQ(c2.steps[5].goals, (std::vector<MethodId>{*d->find_method("make_tea"), *d->find_method("make_coffee")}));
  EXPECT_EQ(c2.steps[5].next.size(), 3u);
  EXPECT_EQ(c2.category, Category::single_goal_correct_steps);
  EXPECT_EQ(scenarios[3].category, Category::multiple_goals_correct_steps);  // Case 4, reconstructed
}

TEST(ScenarioContent, BlocksWrongSteps) {
  auto d = load_shipped("blocks");
  ASSERT_TRUE(d);
  auto scenarios = load_scenario_dir(kDomains + "scenarios/blocks", *d);
  ASSERT_EQ(scenarios.size(), 30u);
  EXPECT_EQ(wrong_indices(scenarios[10]), (std::vector<int>{4, 5}));            // Case 11: W->K inside TUNE
  EXPECT_EQ(wrong_indices(scenarios[13]), (std::vector<int>{4, 5, 11, 12}));    // Case 14: repeats
  EXPECT_EQ(scenarios[19].category, Category::multiple_goals_wrong_steps);      // Case 20
  EXPECT_EQ(scenarios[20].category, Category::multiple_goals_wrong_steps);      // Case 21
  EXPECT_EQ(wrong_indices(scenarios[0]), std::vector<int>{});
}

TEST(ScenarioErrors, ProblemsHavePaths) {
  auto d = load_shipped("kitchen");
  ASSERT_TRUE(d);
  auto doc = json::parse(R"({"format": "d4gr-scenario", "version": 1, "domain": "blocks", "case": 0,
      "category": "sometimes", "goals": ["drink"],
      "steps": [{"step": "fly"}, {"step": "drink", "wrong": 1, "next": ["run"], "goals": ["make_pie"]}]})");
  auto r = parse_scenario(doc.dump(), *d);
  ASSERT_TRUE(std::holds_alternative<LoadError>(r));
  const auto& p = std::get<LoadError>(r).problems;
  EXPECT_TRUE(has_problem(p, "/domain", "\"blocks\""));
  EXPECT_TRUE(has_problem(p, "/case", "positive"));
  EXPECT_TRUE(has_problem(p, "/category", "unknown category"));
  EXPECT_TRUE(has_problem(p, "/goals/0", "is a step, not a goal"));
  EXPECT_TRUE(has_problem(p, "/steps/0/step", "unknown step \"fly\""));
  EXPECT_TRUE(has_problem(p, "/steps/1/wrong", "true or false"));
  EXPECT_TRUE(has_problem(p, "/steps/1/next/0", "unknown step"));
  EXPECT_TRUE(has_problem(p, "/steps/1/goals/0", "unknown goal"));
}

TEST(ScenarioErrors, DirectoryRules) {
  auto d = load_shipped("kitchen");
  ASSERT_TRUE(d);
  EXPECT_TRUE(load_scenario_dir(kDomains + "scenarios/no-such-domain", *d).empty());
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("d4gr_api_test_" + std::to_string(std::random_device{}()));
  fs::create_directories(dir);
  const std::string one = R"({"format": "d4gr-scenario", "version": 1, "domain": "kitchen", "case": 2,
      "title": "t", "category": "single_goal_correct_steps", "goals": ["wash_hand"],
      "steps": [{"step": "turn_on_faucet_1", "goals": [], "next": []}]})";
  std::ofstream(dir / "b.json") << one;
  std::string other = one;
  other.replace(other.find("\"case\": 2"), 9, "\"case\": 1");
  std::ofstream(dir / "a.json") << other;
  std::ofstream(dir / "notes.md") << "not a scenario";
  auto loaded = load_scenario_dir(dir.string(), *d);
  ASSERT_EQ(loaded.size(), 2u);
  EXPECT_EQ(loaded[0].case_number, 1);
  EXPECT_EQ(loaded[1].case_number, 2);
  std::ofstream(dir / "c.json") << one;  // case 2 again
  EXPECT_THROW(load_scenario_dir(dir.string(), *d), ScenarioDirError);
  fs::remove(dir / "c.json");
  std::ofstream(dir / "d.json") << "{";
  try {
    load_scenario_dir(dir.string(), *d);
    ADD_FAILURE() << "expected a ScenarioDirError";
  } catch (const ScenarioDirError& e) {
    EXPECT_NE(std::string(e.what()).find("d.json"), std::string::npos);
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace d4gr::api

namespace d4gr::api {
namespace {

// Recorded runs: sensor updates a step missed, and first readings that differ
// from the domain's (issue 10).
TEST(ScenarioNoise, MissedAndInitialReadingsLoadAndRoundTrip) {
  auto d = load_shipped("kitchen");
  ASSERT_TRUE(d);
  auto doc = json::parse(R"({"format": "d4gr-scenario", "version": 1, "domain": "kitchen", "case": 3,
      "category": "single_goal_correct_steps", "goals": ["wash_hand"],
      "initial_readings": {"faucet_1.state": "on"},
      "steps": [{"step": "turn_on_faucet_1", "missed": ["faucet_1.state"]}, {"step": "rinse_hand", "missed": ["hand_1.dirty", "hand_1.dry"]}]})");
  auto r = parse_scenario(doc.dump(), *d);
  ASSERT_TRUE(std::holds_alternative<Scenario>(r)) << std::get<LoadError>(r).summary();
  const auto& sc = std::get<Scenario>(r);
  ASSERT_EQ(sc.initial_readings.size(), 1u);
  EXPECT_EQ(sc.initial_readings[0].attribute, *d->find_attribute("faucet_1.state"));
  EXPECT_EQ(sc.initial_readings[0].value, *d->attributes[static_cast<std::size_t>(*d->find_attribute("faucet_1.state"))].find_value("on"));
  EXPECT_EQ(sc.steps[0].missed, std::vector<AttributeId>{*d->find_attribute("faucet_1.state")});
  EXPECT_EQ(sc.steps[1].missed.size(), 2u);
  auto again = parse_scenario(scenario_to_json(sc, *d).dump(), *d);
  ASSERT_TRUE(std::holds_alternative<Scenario>(again));
  EXPECT_EQ(std::get<Scenario>(again).steps[1].missed, sc.steps[1].missed);
  EXPECT_EQ(std::get<Scenario>(again).initial_readings.size(), 1u);
}

TEST(ScenarioNoise, ProblemsHavePaths) {
  auto d = load_shipped("kitchen");
  ASSERT_TRUE(d);
  auto doc = json::parse(R"({"format": "d4gr-scenario", "version": 1, "domain": "kitchen", "case": 3,
      "category": "single_goal_correct_steps", "goals": ["wash_hand"],
      "initial_readings": {"faucet_1.colour": "red", "faucet_1.state": "dripping", "hand_1.dry": true},
      "steps": [{"step": "turn_on_faucet_1", "missed": ["hand_1.dry", "nothing.here"]},
                {"step": "rinse_hand", "missed": ["hand_1.dirty", "hand_1.dirty"]},
                {"step": "fly", "missed": ["hand_1.dirty"]}, {"step": "use_soap", "missed": "hand_1.soapy"}]})");
  auto r = parse_scenario(doc.dump(), *d);
  ASSERT_TRUE(std::holds_alternative<LoadError>(r));
  const auto& p = std::get<LoadError>(r).problems;
  EXPECT_TRUE(has_problem(p, "/initial_readings/faucet_1.colour", "unknown sensor"));
  EXPECT_TRUE(has_problem(p, "/initial_readings/faucet_1.state", "no value \"dripping\""));
  EXPECT_TRUE(has_problem(p, "/initial_readings/hand_1.dry", "value name"));
  EXPECT_TRUE(has_problem(p, "/steps/0/missed/0", "has no effect on"));
  EXPECT_TRUE(has_problem(p, "/steps/0/missed/1", "unknown sensor"));
  EXPECT_TRUE(has_problem(p, "/steps/1/missed/1", "listed twice"));
  EXPECT_TRUE(has_problem(p, "/steps/3/missed", "array"));
  for (const auto& q : p) EXPECT_NE(q.path, "/steps/2/missed/0") << q.message;  // the step itself is the problem
}

}  // namespace
}  // namespace d4gr::api
