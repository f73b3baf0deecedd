// Bounded JSON reading (json_text.h): nesting depth, UTF-8, numbers out of range and syntax
// errors each refused with a message that names the problem and its byte, and never holds a
// byte of the input that is not printable UTF-8; excerpts and bounded issues for refusals.
#include "maglev/config/experiment.h"
#include "maglev/config/json_text.h"

#include <gtest/gtest.h>

#include <string>

using maglev::config::excerpt;
using maglev::config::invalid_utf8_at;
using maglev::config::JsonTextError;
using maglev::config::kMaxJsonDepth;
using maglev::config::parse_json_text;
using nlohmann::json;

namespace {

std::string error_of(std::string_view text) {
  try {
    parse_json_text(text);
  } catch (const JsonTextError& e) {
    EXPECT_TRUE(maglev::config::valid_utf8(e.what())) << "the message itself must be valid UTF-8";
    return e.what();
  }
  ADD_FAILURE() << "accepted: " << excerpt(text);
  return "";
}

std::string nested(int depth) { return std::string(static_cast<size_t>(depth), '[') + std::string(static_cast<size_t>(depth), ']'); }

}  // namespace

TEST(JsonText, AcceptsDocumentsUpToTheDepthLimit) {
  EXPECT_EQ(parse_json_text(R"({"a": [1, 2.5, "x", null, true]})")["a"][1], 2.5);
  EXPECT_NO_THROW(parse_json_text(nested(kMaxJsonDepth)));
  // brackets inside strings do not nest
  EXPECT_NO_THROW(parse_json_text("\"" + std::string(1000, '[') + "\""));
  EXPECT_NO_THROW(parse_json_text(R"(["\"[[[[", "\\"])"));
}

TEST(JsonText, RefusesDeepNestingAtParseTime) {
  const auto e = error_of(nested(kMaxJsonDepth + 1));
  EXPECT_NE(e.find("nesting deeper than 64 levels (the limit) at byte 64"), std::string::npos) << e;
  // the issue's 100,000 nested arrays: refused, no stack overflow anywhere
  const auto deep = error_of(std::string(100000, '['));
  EXPECT_NE(deep.find("nesting deeper than 64"), std::string::npos) << deep;
  EXPECT_NE(error_of(std::string(200, '{') + "\"a\":1").find("nesting"), std::string::npos);
}

TEST(JsonText, RefusesInvalidUtf8WithoutEchoingIt) {
  const std::string body = "{\"plant\": {\"preset\": \"\xff\xfe\"}}";
  const auto e = error_of(body);
  EXPECT_NE(e.find("not valid UTF-8 at byte 22"), std::string::npos) << e;
  EXPECT_EQ(e.find('\xff'), std::string::npos);
  // overlong forms, surrogates and code points past U+10FFFF are not UTF-8 either
  EXPECT_EQ(invalid_utf8_at("\xc0\xaf"), 0u);
  EXPECT_EQ(invalid_utf8_at("ok\xed\xa0\x80"), 2u);
  EXPECT_EQ(invalid_utf8_at("\xf4\x90\x80\x80"), 0u);
  EXPECT_EQ(invalid_utf8_at("a\xe2\x82"), 1u);   // cut short
  EXPECT_EQ(invalid_utf8_at("µ€𝄞"), std::string::npos);
}

TEST(JsonText, RefusesNumbersOutOfRangeAndSyntaxErrorsWithShortMessages) {
  const auto e = error_of(R"({"duration_s": 1e999999})");
  EXPECT_NE(e.find("outside the range of a double"), std::string::npos) << e;
  const auto big = error_of("[1" + std::string(100000, '0') + "e999999]");
  EXPECT_LT(big.size(), 200u) << "a long number is not echoed whole";
  const auto syntax = error_of(R"({"a": tru})");
  EXPECT_NE(syntax.find("invalid JSON at byte"), std::string::npos) << syntax;
  EXPECT_EQ(syntax.find("last read"), std::string::npos) << "nlohmann's echo of the input is cut";
  const auto unterminated = error_of("\"" + std::string(100000, 'x'));
  EXPECT_LT(unterminated.size(), 300u) << unterminated.substr(0, 300);
  EXPECT_NE(error_of("").find("invalid JSON"), std::string::npos);
}

TEST(JsonText, ExcerptsArePrintableValidUtf8AndShort) {
  EXPECT_EQ(excerpt("plain"), "plain");
  EXPECT_EQ(excerpt("a\xff" "b"), "a\\xFFb");
  EXPECT_EQ(excerpt("line\nbreak"), "line\\x0Abreak");
  const auto cut = excerpt(std::string(1000, 'x'), 10);
  EXPECT_EQ(cut, "xxxxxxxxxx\xE2\x80\xA6");
  // never cuts a character in two
  const auto euro = excerpt("€€€€", 7);
  EXPECT_TRUE(maglev::config::valid_utf8(euro)) << euro;
  EXPECT_EQ(euro, "€€\xE2\x80\xA6");
}

TEST(JsonText, RefusalsCarryBoundedIssues) {
  std::vector<maglev::config::ConfigIssue> many;
  for (int i = 0; i < 500; ++i) many.push_back({"x" + std::string(5000, 'k'), json(std::string(5000, 'v')).dump(), "bad"});
  const maglev::config::ConfigError e(many);
  const json j = e.to_json();
  ASSERT_EQ(j["issues"].size(), 51u);
  EXPECT_NE(j["issues"][50]["message"].get<std::string>().find("and 450 more problems"), std::string::npos);
  EXPECT_LE(j["issues"][0]["path"].get<std::string>().size(), 210u);
  EXPECT_TRUE(j["issues"][0]["value"].is_string()) << "a cut value is kept as text";
  EXPECT_LE(j["issues"][0]["value"].get<std::string>().size(), 90u);
  EXPECT_LT(j.dump().size(), 40000u);
  // short values stay JSON
  const maglev::config::ConfigError small({{"duration_s", "-1", "must be > 0"}});
  EXPECT_EQ(small.to_json()["issues"][0]["value"], -1);
}
