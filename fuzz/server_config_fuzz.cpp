// libFuzzer target: the server's JSON config file (--config, server::apply_config_text and the
// checks parse_server_options makes after every source).
//
// Properties: refused only with OptionsError (a short, valid message); accepted options pass
// the checks or are refused by them with OptionsError, and their help text is unchanged.
// Planted bug: a refusal of the value 'planted-bug' for an option.
#include "fuzz_common.h"

#include "maglev/server/options.h"

#include <cstddef>
#include <cstdint>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  maglev::server::ServerOptions o;
  try {
    maglev::server::apply_config_text(o, std::string_view(reinterpret_cast<const char*>(data), size), "fuzz.json");
    maglev::server::check_server_options(o);
  } catch (const maglev::server::OptionsError& e) {
    maglev_fuzz::check_message(e.what(), 2000);
    if (maglev_fuzz::planted() && maglev_fuzz::holds_text(e.what(), "= 'planted-bug'")) maglev_fuzz::planted_bug();
  }
  return 0;
}
