#include "d4gr/simulator.hpp"

#include <algorithm>

#include "d4gr/dialogue.hpp"

namespace d4gr {

std::string_view to_string(NoiseMode m) {
  switch (m) {
    case NoiseMode::random: return "random";
    case NoiseMode::scripted: return "scripted";
    case NoiseMode::none: return "none";
  }
  return "random";
}

std::optional<NoiseMode> noise_mode_from_string(std::string_view s) {
  for (auto m : {NoiseMode::random, NoiseMode::scripted, NoiseMode::none})
    if (to_string(m) == s) return m;
  return std::nullopt;
}

World::World(std::shared_ptr<const Domain> domain, double reliability, std::uint64_t seed, NoiseMode noise)
    : domain_(std::move(domain)), reliability_(reliability), noise_(noise), rng_(seed) {
  for (const auto& a : domain_->attributes) {
    state_.push_back(a.initial_true);
    readings_.push_back(a.initial_reading);
  }
}

double World::reliability(AttributeId a) const {
  const auto& attr = domain_->attributes[static_cast<std::size_t>(a)];
  if (!attr.has_sensor) return 0.0;
  return attr.nominal_sensor ? reliability_ : attr.fixed_reliability;
}

std::vector<SensorReading> World::execute(StepId step, std::span<const AttributeId> missed) {
  std::vector<SensorReading> out;
  missed_last_ = false;
  for (const auto& e : domain_->steps[static_cast<std::size_t>(step)].effect) {
    state_[static_cast<std::size_t>(e.attribute)] = e.value;
    // One draw per effect, sensor or not, so the noise stream does not depend
    // on which attributes happen to be watched.
    const double u = rng_.uniform();
    if (!domain_->attributes[static_cast<std::size_t>(e.attribute)].has_sensor) continue;
    const bool reported = noise_ == NoiseMode::none       ? true
                          : noise_ == NoiseMode::scripted ? std::find(missed.begin(), missed.end(), e.attribute) == missed.end()
                                                          : u < reliability(e.attribute);
    if (reported) {
      readings_[static_cast<std::size_t>(e.attribute)] = e.value;
      out.push_back({e.attribute, e.value});
    } else {
      missed_last_ = true;
    }
  }
  return out;
}

Answer simulated_answer(StepId asked, StepId true_step, double error_rate, Rng& rng) {
  const bool truth = asked == true_step;
  const bool flip = error_rate > 0.0 && rng.uniform() < error_rate;
  return (truth != flip) ? Answer::yes : Answer::no;
}

}  // namespace d4gr
