// Private to api/: the one sentence for JSON text that nlohmann refused.
//
// Why: nlohmann's messages end in "; last read: '<the bytes read>'", which
// quotes the input (invalid UTF-8 included, so a later strict dump() of the
// problem throws), and a number out of range is an out_of_range, not a
// parse_error. Every parser in api/ catches nlohmann::json::exception and
// describes it with this.
#pragma once

#include <string>

#include <nlohmann/json.hpp>

namespace d4gr::api::detail {

inline std::string json_error_detail(const nlohmann::json::exception& e) {
  // 406: "number overflow parsing '<digits>'" (1e400, -1e999).
  if (dynamic_cast<const nlohmann::json::out_of_range*>(&e) && e.id == 406) return "a number is out of range";
  if (!dynamic_cast<const nlohmann::json::parse_error*>(&e)) return "the text is not valid JSON";
  std::string what = e.what();
  // "[json.exception.parse_error.101] parse error at line 1, column 3: syntax
  // error while parsing value - invalid literal; last read: '...'": the text
  // before "last read" is nlohmann's own fixed vocabulary and positions.
  if (auto close = what.find("] "); what.rfind("[json.exception", 0) == 0 && close != std::string::npos)
    what.erase(0, close + 2);
  if (auto quoted = what.find("; last read: "); quoted != std::string::npos) what.erase(quoted);
  // Anything else nlohmann might quote: keep printable ASCII only.
  for (char& c : what)
    if (static_cast<unsigned char>(c) < 0x20 || static_cast<unsigned char>(c) >= 0x7f) c = '?';
  return what;
}

}  // namespace d4gr::api::detail
