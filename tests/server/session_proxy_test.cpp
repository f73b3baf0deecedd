// proxy_request (server/lib/session_proxy.h): a holder that accepts and never answers, or that
// is not there, costs the proxying thread its timeout and gives the client a 503 naming it.
#include "session_proxy.h"  // server/lib (white box)

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <gtest/gtest.h>

#include <chrono>

using namespace maglev::server;

TEST(SessionProxy, AFrozenOrAbsentHolderIsA503WithinTheTimeout) {
  boost::asio::io_context ioc;
  // Listens (connections complete in the backlog) and never reads or answers.
  boost::asio::ip::tcp::acceptor frozen(ioc, {boost::asio::ip::make_address("127.0.0.1"), 0});
  const InternalAddress to{"127.0.0.1", frozen.local_endpoint().port()};
  Request req{http::verb::get, "/api/sessions/abc", 11};
  const auto t0 = std::chrono::steady_clock::now();
  const Response res = proxy_request(req, to, "127.0.0.1", std::chrono::seconds(1));
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(res.result(), http::status::service_unavailable);
  EXPECT_NE(res.body().find("cannot be reached"), std::string::npos) << res.body();
  EXPECT_EQ(res[http::field::retry_after], "5");
  EXPECT_LT(s, 4.0);
  frozen.close();
  const Response gone = proxy_request(req, to, "127.0.0.1", std::chrono::seconds(1));   // nothing listens
  EXPECT_EQ(gone.result(), http::status::service_unavailable);
}
