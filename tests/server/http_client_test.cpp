// Outgoing HTTP (http_client.h): which URLs may be reached, their origins for a CSP, and the
// deadline: a peer that accepts the connection and then says nothing costs the deadline, not a
// thread forever.
#include "maglev/server/http_client.h"

#include <boost/asio.hpp>
#include <gtest/gtest.h>

#include <chrono>
#include <thread>

using namespace maglev::server;

TEST(HttpClient, OnlyHttpsOrListedInsecureHostsMayBeReached) {
  EXPECT_EQ(check_outgoing_url("https://lms.example/jwks", {}), "");
  EXPECT_NE(check_outgoing_url("http://lms.example/jwks", {}), "");
  EXPECT_EQ(check_outgoing_url("http://127.0.0.2:8080/jwks", {"127.0.0.2"}), "");
  EXPECT_NE(check_outgoing_url("ftp://lms.example/x", {}), "");
  EXPECT_NE(check_outgoing_url("https://user:pw@lms.example/x", {}), "");
  EXPECT_NE(check_outgoing_url("lms.example/x", {}), "");
  EXPECT_NE(check_outgoing_url("https://lms.example/" + std::string(3000, 'a'), {}), "");
}

TEST(HttpClient, OriginsAreSchemeHostAndPortOnly) {
  EXPECT_EQ(url_origin("https://Moodle.Example.edu/mod/lti/auth.php?x=1"), "https://moodle.example.edu");
  EXPECT_EQ(url_origin("http://127.0.0.2:4567/auth"), "http://127.0.0.2:4567");
  EXPECT_EQ(url_origin("https://lms.example:443/"), "https://lms.example");
  EXPECT_EQ(url_origin("https://a;b.example/"), "") << "nothing a CSP source list could be split at";
  EXPECT_EQ(url_origin("javascript:alert(1)"), "");
  EXPECT_EQ(split_list(" a, b,,c "), (std::vector<std::string>{"a", "b", "c"}));
}

TEST(HttpClient, APeerThatNeverAnswersCostsTheDeadlineNotAThread) {
  boost::asio::io_context io;
  boost::asio::ip::tcp::acceptor acceptor(io, {boost::asio::ip::make_address("127.0.0.1"), 0});
  const auto port = acceptor.local_endpoint().port();
  boost::asio::ip::tcp::socket held(io);
  std::thread silent([&] { acceptor.accept(held); });   // accepts, reads nothing, answers nothing
  HttpClientOptions o;
  o.timeout = std::chrono::milliseconds(300);
  o.insecure_hosts = {"127.0.0.1"};
  BeastHttpClient client(o);
  const auto t0 = std::chrono::steady_clock::now();
  try {
    client.send({"GET", "http://127.0.0.1:" + std::to_string(port) + "/jwks", {}, ""});
    ADD_FAILURE() << "an answer from a silent peer";
  } catch (const HttpClientError& e) {
    EXPECT_NE(std::string(e.what()).find("127.0.0.1"), std::string::npos) << e.what();
  }
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_LT(s, 10.0) << "bounded by the deadline (300 ms), not by the peer";
  silent.join();
}

TEST(HttpClient, AHeaderWithALineBreakIsNotSent) {
  HttpClientOptions o;
  o.insecure_hosts = {"127.0.0.1"};
  BeastHttpClient client(o);
  EXPECT_THROW(client.send({"GET", "http://127.0.0.1:9/x", {{"Authorization", "Bearer a\r\nX-Evil: 1"}}, ""}),
               HttpClientError);
}

// SSRF: a URL from outside (an LMS announces its service URLs in every launch) must not aim the
// lab at its own network. A host that resolves only to non-public addresses is refused before
// anything is sent, unless an operator listed it.
TEST(HttpClient, AHostOnAPrivateAddressIsRefusedUnlessListed) {
  using boost::asio::ip::make_address;
  for (const char* a : {"127.0.0.1", "10.1.2.3", "172.20.0.5", "192.168.1.1", "169.254.169.254", "100.64.0.1", "0.0.0.0",
                        "224.0.0.1", "::1", "fe80::1", "fd00::5", "::ffff:10.0.0.1", "::"})
    EXPECT_TRUE(non_public_address(make_address(a))) << a;
  for (const char* a : {"8.8.8.8", "172.32.0.1", "100.128.0.1", "193.146.1.1", "2001:db8::1", "::ffff:8.8.4.4"})
    EXPECT_FALSE(non_public_address(make_address(a))) << a;

  boost::asio::io_context io;
  boost::asio::ip::tcp::acceptor acceptor(io, {make_address("127.0.0.1"), 0});
  const std::string url = "https://localhost:" + std::to_string(acceptor.local_endpoint().port()) + "/nrps";
  HttpClientOptions o;
  o.timeout = std::chrono::milliseconds(2000);
  BeastHttpClient client(o);
  try {
    client.send({"GET", url, {}, ""});
    ADD_FAILURE() << "sent to localhost";
  } catch (const HttpClientError& e) {
    EXPECT_NE(std::string(e.what()).find("lti_private_hosts"), std::string::npos) << e.what();
  }
  acceptor.non_blocking(true);
  boost::system::error_code ec;
  acceptor.accept(ec);
  EXPECT_EQ(ec, boost::asio::error::would_block) << "nothing connected";
  // listed: it gets through to the connection (and then fails the TLS handshake with this acceptor)
  o.private_hosts = {"localhost"};
  BeastHttpClient listed(o);
  try {
    listed.send({"GET", url, {}, ""});
  } catch (const HttpClientError& e) {
    EXPECT_EQ(std::string(e.what()).find("lti_private_hosts"), std::string::npos) << e.what();
  }
}
