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

namespace {

// "I don't know", "not sure", "no idea", "I can't remember", "maybe": the
// person cannot say. Their "no"/"not"/"don't" must not read as a denial,
// which would run the wrong-step repair and instruct.
bool hedges(const std::vector<std::string>& w) {
  auto at = [&](std::size_t i) -> std::string_view { return i < w.size() ? std::string_view(w[i]) : std::string_view(); };
  for (std::size_t i = 0; i < w.size(); ++i) {
    if (any_of(w[i], {"maybe", "perhaps", "possibly", "dunno", "unsure", "forgot", "forget", "forgotten", "idk"})) return true;
    const std::string_view a = at(i + 1), b = at(i + 2);
    if (any_of(w[i], {"dont", "didnt", "cant", "cannot", "couldnt"}) &&
        (a == "know" || a == "remember" || a == "recall" || a == "recollect" || a == "tell" || a == "say"))
      return true;
    if ((w[i] == "do" || w[i] == "did" || w[i] == "can" || w[i] == "could") && a == "not" &&
        (b == "know" || b == "remember" || b == "recall" || b == "tell" || b == "say"))
      return true;
    if (w[i] == "not" && (a == "sure" || a == "certain" || a == "know")) return true;
    if (w[i] == "no" && (a == "idea" || a == "clue")) return true;
    if (w[i] == "who" && a == "knows") return true;
  }
  return false;
}

// A question back or a remark about something else ("where is my cat?", "is it
// lunch time"): not an answer to "Did you just ...?".
bool asks_back(std::string_view text, const std::vector<std::string>& w) {
  std::size_t end = text.find_last_not_of(" \t\r\n.!");
  if (end != std::string_view::npos && text[end] == '?') return true;
  return !w.empty() && any_of(w.front(), {"what", "whats", "where", "wheres", "when", "who", "why", "how", "which", "is",
                                          "are", "can", "could", "will", "would", "should", "does", "do"});
}

}  // namespace

Answer classify_answer(std::string_view text) {
  // The paper's bag of words (yes: yes yeah sure yup; no: no nope other not),
  // widened with the usual forms and contractions of a spoken answer.
  const auto words = words_of(text);
  if (hedges(words) || asks_back(text, words)) return Answer::unclear;
  bool yes = false, no = false;
  for (std::size_t i = 0; i < words.size(); ++i) {
    const auto& w = words[i];
    if (any_of(w, {"yes", "yeah", "yea", "yep", "yup", "sure", "correct", "right", "ok", "okay", "affirmative", "did", "done", "ja", "si", "oui"}))
      yes = true;
    if (any_of(w, {"no", "nope", "nah", "not", "other", "didnt", "havent", "hadnt", "wasnt", "isnt", "never", "wrong", "incorrect", "nothing", "yet"}))
      no = true;
    // "I don't (think so)" denies; "I don't like tea" is about something else.
    if (w == "dont" && (i + 1 == words.size() || words[i + 1] == "think")) no = true;
  }
  // "yes I did": "did" only supports yes; a negation anywhere wins over it, so
  // "no I did not" and "I didn't" are no while "yes I did" is yes.
  if (no) {
    // Both an explicit yes word and a negation: unclear, unless the yes came
    // only from "did"/"done" (which any negation overrides).
    bool explicit_yes = false;
    for (const auto& w : words)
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
