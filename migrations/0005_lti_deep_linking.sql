-- 0005_lti_deep_linking: LTI Deep Linking 2.0 (docs/lti.md). An instructor's deep linking
-- launch ("add an activity" in the LMS) waits here while they pick a lab assignment; the
-- response that goes back to the LMS deletes the row, so each request is answered once. Only a
-- hash of the request's token (in the page's address) is kept. And the LMS's resource links that
-- point at a lab assignment, so that a later launch of the link lands on it.

CREATE TABLE lti_deep_links (
  token_hash    TEXT    PRIMARY KEY,
  user_id       INTEGER NOT NULL REFERENCES users (id) ON DELETE CASCADE,
  platform_id   INTEGER NOT NULL REFERENCES lti_platforms (id) ON DELETE CASCADE,
  deployment_id TEXT    NOT NULL,
  course_id     INTEGER NOT NULL REFERENCES courses (id) ON DELETE CASCADE,
  settings      TEXT    NOT NULL,                -- the deep_linking_settings claim (JSON)
  created_at_ms INTEGER NOT NULL,
  expires_at_ms INTEGER NOT NULL
);
CREATE INDEX lti_deep_links_expiry ON lti_deep_links (expires_at_ms);

CREATE TABLE lti_resource_links (
  platform_id      INTEGER NOT NULL REFERENCES lti_platforms (id) ON DELETE CASCADE,
  resource_link_id TEXT    NOT NULL,
  assignment_id    INTEGER NOT NULL REFERENCES assignments (id) ON DELETE CASCADE,
  PRIMARY KEY (platform_id, resource_link_id)
) WITHOUT ROWID;
