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

}  // namespace
}  // namespace d4gr
