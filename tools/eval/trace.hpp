// d4gr-eval --trace: one JSON line per (trial, step) of a run, so a run can be
// read (and compared with a reference) step by step.
#pragma once

#include <string>

#include "d4gr/evaluation.hpp"

namespace d4gr::eval {

struct TraceContext {
  const Domain* domain = nullptr;
  int case_number = 0;
  PolicyKind policy = PolicyKind::htn;
  double reliability = 0.0;
};

// The line for one step, without the newline. Goal masses are as the
// recognizer computes them (not normalised); `next` lists every step with a
// non-zero mass.
std::string trace_line(const TraceContext& context, const TraceStep& step);

}  // namespace d4gr::eval
