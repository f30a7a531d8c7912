// Small hand-made domains whose posteriors are computed by hand in the tests.
#pragma once

#include <memory>

#include "d4gr/domain.hpp"

namespace d4gr::test {

// One light (on/off, belief on 0.1), one goal "flash" = turn_on then turn_off.
inline std::shared_ptr<const Domain> light_domain() {
  auto d = std::make_shared<Domain>();
  d->name = "light";
  Attribute light;
  light.object = "light_1";
  light.name = "state";
  light.id = "light_1.state";
  light.values = {"on", "off"};
  light.initial_belief = {0.1, 0.9};
  light.initial_true = 1;
  light.initial_reading = 1;
  d->attributes.push_back(light);
  d->steps.push_back({"turn_on", "turn on the light", {{0, {1}}}, {{0, 0}}});
  d->steps.push_back({"turn_off", "turn off the light", {{0, {0}}}, {{0, 1}}});
  Method flash;
  flash.name = "flash";
  flash.text = "flash the light";
  flash.goal = true;
  flash.start_steps = {0};
  flash.branches.push_back({{}, {{0, {}, {}}, {1, {0}, {}}}});
  d->methods.push_back(flash);
  d->finalize();
  return d;
}

}  // namespace d4gr::test
