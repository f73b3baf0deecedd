-- PostgreSQL's migration 0005: the schema of migrations/0005_lti_deep_linking.sql in PostgreSQL's types (BIGINT,
-- DOUBLE PRECISION, BYTEA, identity keys, TEXT COLLATE "C" for SQLite's byte order). Keep the
-- two files of a number equivalent: tests/server/schema_test.cpp compares the schemas.
-- 0005_lti_deep_linking: LTI Deep Linking 2.0 (docs/lti.md). An instructor's deep linking
-- launch ("add an activity" in the LMS) waits here while they pick a lab assignment; the
-- response that goes back to the LMS deletes the row, so each request is answered once. Only a
-- hash of the request's token (in the page's address) is kept. And the LMS's resource links that
-- point at a lab assignment, so that a later launch of the link lands on it.

CREATE TABLE lti_deep_links (
  token_hash    TEXT COLLATE "C"    PRIMARY KEY,
  user_id       BIGINT NOT NULL REFERENCES users (id) ON DELETE CASCADE,
  platform_id   BIGINT NOT NULL REFERENCES lti_platforms (id) ON DELETE CASCADE,
  deployment_id TEXT COLLATE "C"    NOT NULL,
  course_id     BIGINT NOT NULL REFERENCES courses (id) ON DELETE CASCADE,
  settings      TEXT COLLATE "C"    NOT NULL,                -- the deep_linking_settings claim (JSON)
  created_at_ms BIGINT NOT NULL,
  expires_at_ms BIGINT NOT NULL
);
CREATE INDEX lti_deep_links_expiry ON lti_deep_links (expires_at_ms);

CREATE TABLE lti_resource_links (
  platform_id      BIGINT NOT NULL REFERENCES lti_platforms (id) ON DELETE CASCADE,
  resource_link_id TEXT COLLATE "C"    NOT NULL,
  assignment_id    BIGINT NOT NULL REFERENCES assignments (id) ON DELETE CASCADE,
  PRIMARY KEY (platform_id, resource_link_id)
);
