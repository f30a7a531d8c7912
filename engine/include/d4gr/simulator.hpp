// The simulated world of the experiments (algorithm.md §3): it executes a
// scenario's true steps on the real world state and senses them noisily.
// Noise is a missed update: each effect's sensor reports the new value with
// its reliability r and otherwise keeps its previous reading and reports
// nothing. Sensors of attributes a step does not touch never change.
// NoiseMode::scripted replays given misses instead (a recorded run), none
// reports every effect.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string_view>
#include <vector>

#include "d4gr/dialogue.hpp"
#include "d4gr/domain.hpp"
#include "d4gr/recognizer.hpp"
#include "d4gr/rng.hpp"

namespace d4gr {

enum class NoiseMode {
  random,    // each effect missed with probability 1 - r (the paper's simulator)
  scripted,  // exactly the listed sensors miss their update
  none,      // every effect is reported
};
std::string_view to_string(NoiseMode m);
std::optional<NoiseMode> noise_mode_from_string(std::string_view s);

class World {
 public:
  World(std::shared_ptr<const Domain> domain, double reliability, std::uint64_t seed,
        NoiseMode noise = NoiseMode::random);

  // Executes `step` on the real state; returns the readings the sensors report.
  // `missed` is used by NoiseMode::scripted only.
  std::vector<SensorReading> execute(StepId step, std::span<const AttributeId> missed = {});
  // A watched effect of the last executed step went unreported (part of the truth
  // of "the step needs help").
  bool missed_last() const { return missed_last_; }

  ValueId value(AttributeId a) const { return state_[static_cast<std::size_t>(a)]; }
  ValueId reading(AttributeId a) const { return readings_[static_cast<std::size_t>(a)]; }
  double reliability(AttributeId a) const;

 private:
  std::shared_ptr<const Domain> domain_;
  double reliability_;
  NoiseMode noise_;
  Rng rng_;
  std::vector<ValueId> state_;
  std::vector<ValueId> readings_;
  bool missed_last_ = false;
};

// Simulated person's answer to "Did you just <asked>?": truthful, flipped
// with probability `error_rate`.
Answer simulated_answer(StepId asked, StepId true_step, double error_rate, Rng& rng);

}  // namespace d4gr
