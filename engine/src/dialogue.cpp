#include "d4gr/dialogue.hpp"

#include <algorithm>
#include <array>
#include <cctype>

namespace d4gr {

std::string_view to_string(Answer a) {
  switch (a) {
    case Answer::yes: return "yes";
    case Answer::no: return "no";
    case Answer::unclear: return "unclear";
  }
  return "unclear";
}

std::string_view to_string(DecisionKind k) {
  switch (k) {
    case DecisionKind::wait: return "wait";
    case DecisionKind::ask: return "ask";
    case DecisionKind::inform: return "inform";
  }
  return "wait";
}

namespace {

std::vector<std::string> words_of(std::string_view text) {
  std::vector<std::string> words;
  std::string cur;
  auto flush = [&] {
    if (!cur.empty()) words.push_back(cur);
    cur.clear();
  };
  for (char ch : text) {
    const auto c = static_cast<unsigned char>(ch);
    if (std::isalnum(c)) cur.push_back(static_cast<char>(std::tolower(c)));
    else if (c == '\'' || c == 0xE2) continue;  // keep "didn't" as "didnt" (also typographic quotes)
    else if (c >= 0x80) continue;
    else flush();
  }
  flush();
  return words;
}

bool any_of(const std::string& w, std::initializer_list<std::string_view> list) {
  return std::find(list.begin(), list.end(), w) != list.end();
}

}  // namespace

Answer classify_answer(std::string_view text) {
  // The paper's bag of words (yes: yes yeah sure yup; no: no nope other not),
  // widened with the usual forms and contractions of a spoken answer.
  bool yes = false, no = false;
  for (const auto& w : words_of(text)) {
    if (any_of(w, {"yes", "yeah", "yea", "yep", "yup", "sure", "correct", "right", "ok", "okay", "affirmative", "did", "done", "ja", "si", "oui"}))
      yes = true;
    if (any_of(w, {"no", "nope", "nah", "not", "other", "didnt", "havent", "hadnt", "dont", "wasnt", "isnt", "never", "wrong", "incorrect", "nothing", "yet"}))
      no = true;
  }
  // "yes I did": "did" only supports yes; a negation anywhere wins over it, so
  // "no I did not" and "I didn't" are no while "yes I did" is yes.
  if (no) {
    // Both an explicit yes word and a negation: unclear, unless the yes came
    // only from "did"/"done" (which any negation overrides).
    bool explicit_yes = false;
    for (const auto& w : words_of(text))
      if (any_of(w, {"yes", "yeah", "yea", "yep", "yup", "sure", "correct", "affirmative"})) explicit_yes = true;
    return explicit_yes ? Answer::unclear : Answer::no;
  }
  return yes ? Answer::yes : Answer::unclear;
}

std::string question_text(const Domain& d, StepId s) {
  return "Did you just " + d.steps[static_cast<std::size_t>(s)].text + "?";
}

std::string instruction_text(const Domain& d, StepId s) {
  return "Please " + d.steps[static_cast<std::size_t>(s)].text + ".";
}

}  // namespace d4gr
