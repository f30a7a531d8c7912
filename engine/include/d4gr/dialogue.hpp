// The words of the dialogue: what the robot can decide after a step (wait,
// ask "Did you just <step>?", or inform the next instruction), the person's
// answer, and how the answer is understood and folded into the belief.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "d4gr/domain.hpp"

namespace d4gr {

enum class Answer { yes, no, unclear };
std::string_view to_string(Answer a);

// Bag-of-words understanding of a spoken or typed answer (the paper's lists
// plus common forms): case and punctuation insensitive; "not yet", "I didn't",
// "no, I turned it off" are no; "yes I did", "sure" are yes; both or neither
// (e.g. "hmm", ""), a hedge ("I don't know", "not sure", "no idea", "I can't
// remember", "maybe") and a question back or a remark about something else
// ("where is my cat?", "I don't like tea") are unclear, never no.
Answer classify_answer(std::string_view text);

struct Question {
  StepId step = 0;
  std::string text;  // "Did you just turn on the faucet?"
};

struct Instruction {
  StepId step = 0;
  std::string text;  // "Please use the soap."
  double probability = 0.0;
};

enum class DecisionKind { wait, ask, inform };
std::string_view to_string(DecisionKind k);

struct Decision {
  DecisionKind kind = DecisionKind::wait;
  std::optional<Question> question;        // kind == ask
  std::optional<Instruction> instruction;  // kind == inform
};

// How an answer reweights the explanations (algorithm.md §4.4). An explanation
// is consistent with "yes, I did x" when x is in its pending set, and with "no"
// when its pending set holds some step other than x. The default is the
// paper's language table (0.99 / 0.01); `final_code()` is the research code's
// 1 / 0.5 reweighting with the answer flipped when a wrong step is suspected.
struct AnswerModel {
  double consistent = 0.99;
  double inconsistent = 0.01;
  bool flip_when_wrong_step = false;
  static AnswerModel paper() { return {}; }
  static AnswerModel final_code() { return {1.0, 0.5, true}; }
};

std::string question_text(const Domain& d, StepId s);
std::string instruction_text(const Domain& d, StepId s);

}  // namespace d4gr
