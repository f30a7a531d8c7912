#include <gtest/gtest.h>

#include "d4gr/dialogue.hpp"

namespace d4gr {
namespace {

TEST(ClassifyAnswer, PaperBagOfWords) {
  for (const char* t : {"yes", "Yeah", "sure", "yup", "YES!"}) EXPECT_EQ(classify_answer(t), Answer::yes) << t;
  for (const char* t : {"no", "Nope", "the other one", "not", "NO."}) EXPECT_EQ(classify_answer(t), Answer::no) << t;
}

TEST(ClassifyAnswer, EverydayForms) {
  EXPECT_EQ(classify_answer("not yet"), Answer::no);
  EXPECT_EQ(classify_answer("I didn't"), Answer::no);
  EXPECT_EQ(classify_answer("I didn\u2019t"), Answer::no);
  EXPECT_EQ(classify_answer("yes I did"), Answer::yes);
  EXPECT_EQ(classify_answer("no, I turned it off"), Answer::no);
  EXPECT_EQ(classify_answer("Yes, I did."), Answer::yes);
  EXPECT_EQ(classify_answer("no I did not"), Answer::no);
}

TEST(ClassifyAnswer, UnclearWhenNeitherOrBoth) {
  EXPECT_EQ(classify_answer("hmm"), Answer::unclear);
  EXPECT_EQ(classify_answer(""), Answer::unclear);
  EXPECT_EQ(classify_answer("   ...  "), Answer::unclear);
  EXPECT_EQ(classify_answer("yes no"), Answer::unclear);
  EXPECT_EQ(classify_answer("what is the weather"), Answer::unclear);
}

// Issue 9: a person who cannot say must not be read as denying the step (a
// "no" runs the wrong-step repair and gives an instruction).
TEST(ClassifyAnswer, IDontKnowIsUnclear) {
  for (const char* t : {"I don't know", "I dont know", "don't know", "I do not know", "Dunno"})
    EXPECT_EQ(classify_answer(t), Answer::unclear) << t;
}

TEST(ClassifyAnswer, NotSureIsUnclear) {
  for (const char* t : {"not sure", "I'm not sure", "Not certain.", "I'm unsure"}) EXPECT_EQ(classify_answer(t), Answer::unclear) << t;
}

TEST(ClassifyAnswer, NoIdeaIsUnclear) {
  for (const char* t : {"no idea", "No idea!", "I have no clue"}) EXPECT_EQ(classify_answer(t), Answer::unclear) << t;
}

TEST(ClassifyAnswer, ICantRememberIsUnclear) {
  for (const char* t : {"I can't remember", "I cannot remember", "I don't remember", "can't recall", "I forgot"})
    EXPECT_EQ(classify_answer(t), Answer::unclear) << t;
}

TEST(ClassifyAnswer, MaybeIsUnclear) {
  for (const char* t : {"maybe", "Maybe, yes", "perhaps not", "possibly"}) EXPECT_EQ(classify_answer(t), Answer::unclear) << t;
}

TEST(ClassifyAnswer, AnAnswerAboutSomethingElseIsUnclear) {
  for (const char* t : {"where is my cat?", "Is it lunch time", "I don't like tea", "what did you say?", "Why?"})
    EXPECT_EQ(classify_answer(t), Answer::unclear) << t;
  // ... while a plain denial stays a denial.
  for (const char* t : {"I don't think so", "No, I don't", "no, not yet"}) EXPECT_EQ(classify_answer(t), Answer::no) << t;
}

}  // namespace
}  // namespace d4gr
