// LTI 1.3 Advantage test platform (a fake LMS) for testing the maglev-lab
// server as an LTI 1.3 tool.
//
// It is written independently of the tool and shares no code with it. Every
// JWT / JWK operation uses the `jose` package, except the one deliberately
// malformed token (`tamper: 'hs256-public-key'`), which is built by hand with
// node:crypto because it is an attack token that a correct library would not
// help produce on purpose.
//
// Specifications followed (section titles are those of the 1EdTech documents):
//   - LTI Core 1.3                       https://www.imsglobal.org/spec/lti/v1p3/
//       "Required message claims", "Optional message claims", "Resource link launch request message"
//   - 1EdTech Security Framework 1.0     https://www.imsglobal.org/spec/security/v1p0/
//       "OpenID Connect Launch Flow" (third-party initiated login, authentication request/response),
//       "Using JSON Web Tokens with OAuth 2.0 Client Credentials Grant", "Key Set URL"
//   - OAuth 2.0 RFC 6749 §4.4 (client credentials), §5.1/§5.2 (token response / errors)
//   - RFC 7523 §2.2 / §3 (JWT for client authentication), RFC 6750 §3 (bearer token errors)
//   - LTI Deep Linking 2.0               https://www.imsglobal.org/spec/lti-dl/v2p0/
//       "Deep linking request message", "Deep linking response message", "Content item types"
//   - LTI Names and Role Provisioning Services 2.0   https://www.imsglobal.org/spec/lti-nrps/v2p0/
//       "Membership container media type", "Limit query parameter", "Role query parameter"
//   - LTI Assignment and Grade Services 2.0          https://www.imsglobal.org/spec/lti-ags/v2p0/
//       "Line item service", "Result service", "Score publish service"
//
// Usage (see platform_selftest.mjs for a complete example):
//   const platform = await startPlatform({ toolBase: 'http://127.0.0.1:8080' });
//   const { loginUrl } = platform.prepareLaunch({ user: {...}, roles: [...], context: {...} });
//   // ... drive a browser / HTTP client to loginUrl ...
//   await platform.close();

import http from 'node:http';
import crypto from 'node:crypto';
import {
  SignJWT,
  UnsecuredJWT,
  jwtVerify,
  createRemoteJWKSet,
  generateKeyPair,
  exportJWK,
  exportSPKI,
  base64url,
} from 'jose';

// ---------------------------------------------------------------------------
// Well-known names
// ---------------------------------------------------------------------------

/** LTI claim names (LTI Core 1.3 "Required message claims" / "Optional message claims"). */
export const CLAIMS = Object.freeze({
  MESSAGE_TYPE: 'https://purl.imsglobal.org/spec/lti/claim/message_type',
  VERSION: 'https://purl.imsglobal.org/spec/lti/claim/version',
  DEPLOYMENT_ID: 'https://purl.imsglobal.org/spec/lti/claim/deployment_id',
  TARGET_LINK_URI: 'https://purl.imsglobal.org/spec/lti/claim/target_link_uri',
  RESOURCE_LINK: 'https://purl.imsglobal.org/spec/lti/claim/resource_link',
  ROLES: 'https://purl.imsglobal.org/spec/lti/claim/roles',
  CONTEXT: 'https://purl.imsglobal.org/spec/lti/claim/context',
  TOOL_PLATFORM: 'https://purl.imsglobal.org/spec/lti/claim/tool_platform',
  LAUNCH_PRESENTATION: 'https://purl.imsglobal.org/spec/lti/claim/launch_presentation',
  CUSTOM: 'https://purl.imsglobal.org/spec/lti/claim/custom',
  NRPS: 'https://purl.imsglobal.org/spec/lti-nrps/claim/namesroleservice',
  AGS: 'https://purl.imsglobal.org/spec/lti-ags/claim/endpoint',
  DL_SETTINGS: 'https://purl.imsglobal.org/spec/lti-dl/claim/deep_linking_settings',
  DL_CONTENT_ITEMS: 'https://purl.imsglobal.org/spec/lti-dl/claim/content_items',
  DL_DATA: 'https://purl.imsglobal.org/spec/lti-dl/claim/data',
  DL_MSG: 'https://purl.imsglobal.org/spec/lti-dl/claim/msg',
  DL_LOG: 'https://purl.imsglobal.org/spec/lti-dl/claim/log',
  DL_ERRORMSG: 'https://purl.imsglobal.org/spec/lti-dl/claim/errormsg',
  DL_ERRORLOG: 'https://purl.imsglobal.org/spec/lti-dl/claim/errorlog',
});

/** OAuth 2.0 scopes of LTI Advantage services. */
export const SCOPES = Object.freeze({
  LINEITEM: 'https://purl.imsglobal.org/spec/lti-ags/scope/lineitem',
  LINEITEM_READONLY: 'https://purl.imsglobal.org/spec/lti-ags/scope/lineitem.readonly',
  RESULT_READONLY: 'https://purl.imsglobal.org/spec/lti-ags/scope/result.readonly',
  SCORE: 'https://purl.imsglobal.org/spec/lti-ags/scope/score',
  NRPS: 'https://purl.imsglobal.org/spec/lti-nrps/scope/contextmembership.readonly',
});

/** Media types of the LTI Advantage services. */
export const MEDIA = Object.freeze({
  NRPS_CONTAINER: 'application/vnd.ims.lti-nrps.v2.membershipcontainer+json',
  LINEITEM: 'application/vnd.ims.lis.v2.lineitem+json',
  LINEITEM_CONTAINER: 'application/vnd.ims.lis.v2.lineitemcontainer+json',
  RESULT_CONTAINER: 'application/vnd.ims.lis.v2.resultcontainer+json',
  SCORE: 'application/vnd.ims.lis.v1.score+json',
});

/** A few LIS v2 role URIs (LTI Core 1.3 "Role vocabularies"). */
export const ROLES = Object.freeze({
  LEARNER: 'http://purl.imsglobal.org/vocab/lis/v2/membership#Learner',
  INSTRUCTOR: 'http://purl.imsglobal.org/vocab/lis/v2/membership#Instructor',
  TEACHING_ASSISTANT: 'http://purl.imsglobal.org/vocab/lis/v2/membership/Instructor#TeachingAssistant',
  CONTENT_DEVELOPER: 'http://purl.imsglobal.org/vocab/lis/v2/membership#ContentDeveloper',
  ADMINISTRATOR: 'http://purl.imsglobal.org/vocab/lis/v2/membership#Administrator',
  INSTITUTION_STUDENT: 'http://purl.imsglobal.org/vocab/lis/v2/institution/person#Student',
  INSTITUTION_FACULTY: 'http://purl.imsglobal.org/vocab/lis/v2/institution/person#Faculty',
  SYSTEM_ADMINISTRATOR: 'http://purl.imsglobal.org/vocab/lis/v2/system/person#Administrator',
});

/** The id_token tamper modes understood by prepareLaunch(). */
export const TAMPER_MODES = Object.freeze([
  'bad-signature', 'alg-none', 'hs256-public-key', 'wrong-aud', 'expired',
  'unknown-deployment', 'missing-roles', 'missing-version', 'wrong-nonce',
  'unknown-kid', 'replay',
]);

/** Fault modes understood by setDown(). */
export const DOWN_MODES = Object.freeze([null, '503', '429', 'refuse']);

const CLIENT_ASSERTION_TYPE = 'urn:ietf:params:oauth:client-assertion-type:jwt-bearer';
const ACTIVITY_PROGRESS = new Set(['Initialized', 'Started', 'InProgress', 'Submitted', 'Completed']);
const GRADING_PROGRESS = new Set(['FullyGraded', 'Pending', 'PendingManual', 'Failed', 'NotReady']);
const SUPPORTED_SCOPES = new Set(Object.values(SCOPES));
const MAX_BODY = 1024 * 1024;

// ---------------------------------------------------------------------------
// Small helpers
// ---------------------------------------------------------------------------

const randomId = (prefix, bytes = 9) => `${prefix}-${crypto.randomBytes(bytes).toString('hex')}`;
const nowSeconds = () => Math.floor(Date.now() / 1000);

function escapeHtml(s) {
  return String(s).replace(/[&<>"']/g, (c) => ({
    '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;',
  })[c]);
}

/** A handler-level error that becomes an HTTP answer. */
class HttpError extends Error {
  constructor(status, message, { json, headers } = {}) {
    super(message);
    this.status = status;
    this.json = json; // when set, answered as JSON instead of text
    this.headers = headers || {};
  }
}

function send(res, status, body, headers = {}) {
  const buf = body === undefined || body === null ? null : Buffer.from(body);
  const h = { 'Cache-Control': 'no-store', ...headers };
  if (buf) h['Content-Length'] = String(buf.length);
  res.writeHead(status, h);
  res.end(buf);
}
const sendText = (res, status, text, headers = {}) =>
  send(res, status, `${text}\n`, { 'Content-Type': 'text/plain; charset=utf-8', ...headers });
const sendJson = (res, status, obj, contentType = 'application/json', headers = {}) =>
  send(res, status, JSON.stringify(obj), { 'Content-Type': contentType, ...headers });
const sendHtml = (res, status, html, headers = {}) =>
  send(res, status, html, { 'Content-Type': 'text/html; charset=utf-8', ...headers });

function mediaTypeOf(req) {
  return String(req.headers['content-type'] || '').split(';')[0].trim().toLowerCase();
}

/** True when the Accept header lists `mediaType` (or, when not strict, a wildcard / application/json). */
function accepts(req, mediaType, strict) {
  const listed = String(req.headers.accept || '')
    .split(',')
    .map((s) => s.split(';')[0].trim().toLowerCase())
    .filter(Boolean);
  if (listed.includes(mediaType)) return true;
  if (strict) return false;
  return listed.length === 0 || listed.includes('*/*') || listed.includes('application/*') ||
    listed.includes('application/json');
}

async function readBody(req) {
  const chunks = [];
  let size = 0;
  for await (const chunk of req) {
    size += chunk.length;
    if (size > MAX_BODY) throw new HttpError(413, 'request body too large');
    chunks.push(chunk);
  }
  return Buffer.concat(chunks).toString('utf8');
}

async function readForm(req) {
  if (mediaTypeOf(req) !== 'application/x-www-form-urlencoded') {
    throw new HttpError(415, 'expected Content-Type application/x-www-form-urlencoded');
  }
  return new URLSearchParams(await readBody(req));
}

async function readJson(req, mediaType) {
  if (mediaTypeOf(req) !== mediaType) {
    throw new HttpError(415, `expected Content-Type ${mediaType}, got "${req.headers['content-type'] || ''}"`);
  }
  const text = await readBody(req);
  try {
    const value = JSON.parse(text);
    if (value === null || typeof value !== 'object' || Array.isArray(value)) throw new Error('not an object');
    return value;
  } catch {
    throw new HttpError(400, 'body is not a JSON object');
  }
}

/** ISO 8601 date-time. Returns the instant as BigInt nanoseconds since the epoch (keeps sub-ms precision). */
function parseTimestamp(ts, requireSubSecond) {
  const m = typeof ts === 'string' &&
    /^(\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2})(?:\.(\d{1,9}))?(Z|[+-]\d{2}:\d{2})$/.exec(ts);
  if (!m) return null;
  if (requireSubSecond && !m[2]) return null;
  const wholeMs = Date.parse(`${m[1]}${m[3]}`);
  if (Number.isNaN(wholeMs)) return null;
  return BigInt(wholeMs) * 1000000n + BigInt((m[2] || '').padEnd(9, '0'));
}

function pageOf(list, url, defaultLimit) {
  // Paging shared by NRPS ("Limit query parameter") and the AGS containers:
  // `limit` picks the page size, our own `page` (1-based) the page, and a
  // `Link: <...>; rel="next"` header (RFC 8288) points at the next page.
  const limitParam = url.searchParams.get('limit');
  let limit = defaultLimit;
  if (limitParam !== null) {
    limit = Number(limitParam);
    if (!Number.isInteger(limit) || limit < 1) throw new HttpError(400, 'limit must be a positive integer');
  }
  const pageParam = url.searchParams.get('page');
  const page = pageParam === null ? 1 : Number(pageParam);
  if (!Number.isInteger(page) || page < 1) throw new HttpError(400, 'page must be a positive integer');
  const start = (page - 1) * limit;
  const items = list.slice(start, start + limit);
  const headers = {};
  if (start + limit < list.length) {
    const next = new URL(url.href);
    next.searchParams.set('limit', String(limit));
    next.searchParams.set('page', String(page + 1));
    headers.Link = `<${next.href}>; rel="next"`;
  }
  return { items, headers };
}

// ---------------------------------------------------------------------------
// The platform
// ---------------------------------------------------------------------------

/**
 * Start the test platform.
 *
 * @param {object} options
 * @param {string} [options.host='127.0.0.2']  loopback address to listen on (not the tool's: another cookie site)
 * @param {number} [options.port=0]            0 picks a free port
 * @param {string}  options.toolBase           e.g. 'http://127.0.0.1:8080' (required)
 * @param {string} [options.toolJwksUrl]       default `${toolBase}/lti/jwks`
 * @param {string} [options.toolLoginUrl]      default `${toolBase}/lti/login`
 * @param {string} [options.toolLaunchUrl]     default target_link_uri, `${toolBase}/lti/launch`
 * @param {string} [options.clientId='maglev-client-1']
 * @param {string} [options.deploymentId='dep-1']
 * @param {string} [options.issuer]            default the platform's base URL `http://host:port`
 * @param {boolean}[options.strictAccept=true] services demand their exact media type in Accept
 * @param {boolean}[options.requireSubSecondTimestamps=true] AGS score timestamps need fractional seconds
 * @param {number} [options.tokenTtlSeconds=3600] access token lifetime (expires_in)
 */
export async function startPlatform(options = {}) {
  const {
    host = '127.0.0.2',
    port = 0,
    toolBase,
    clientId = 'maglev-client-1',
    deploymentId = 'dep-1',
    strictAccept = true,
    requireSubSecondTimestamps = true,
    tokenTtlSeconds = 3600,
    nrpsPageSize = 100,   // members per NRPS page when the tool sends no limit
  } = options;
  if (!toolBase) throw new TypeError('startPlatform: options.toolBase is required');
  const toolBaseUrl = new URL(toolBase);
  const toolBaseStr = toolBaseUrl.href.replace(/\/$/, '');
  const toolJwksUrl = options.toolJwksUrl || `${toolBaseStr}/lti/jwks`;
  const toolLoginUrl = options.toolLoginUrl || `${toolBaseStr}/lti/login`;
  const toolLaunchUrl = options.toolLaunchUrl || `${toolBaseStr}/lti/launch`;

  // --- keys (Security Framework "Key Set URL": the platform publishes its public keys as a JWKS) ---
  const keys = new Map(); // kid -> { kid, privateKey, publicKey, jwk, spki }
  async function makeKey() {
    const { publicKey, privateKey } = await generateKeyPair('RS256', { modulusLength: 2048 });
    const kid = randomId('plat-key', 6);
    const jwk = { ...(await exportJWK(publicKey)), kid, alg: 'RS256', use: 'sig' };
    return { kid, publicKey, privateKey, jwk, spki: await exportSPKI(publicKey) };
  }
  const first = await makeKey();
  keys.set(first.kid, first);
  let activeKid = first.kid;
  // A key that is never published, for tamper 'unknown-kid'.
  const strayKey = await makeKey();

  // The tool's key set, fetched on demand; a zero cooldown lets jose refetch at once
  // when the tool rotates its key (unknown kid).
  const toolJwks = createRemoteJWKSet(new URL(toolJwksUrl), { cooldownDuration: 0, cacheMaxAge: 60_000 });

  // --- state ---
  const launches = new Map(); // ltiMessageHint -> launch record
  const members = new Map(); // contextId -> [member]
  const contexts = new Map(); // contextId -> {id,label,title}
  const lineItems = new Map(); // line item id (URL) -> public line item JSON
  const lineItemContext = new Map(); // line item id -> contextId
  const lastScoreTs = new Map(); // `${lineItemId}\n${userId}` -> BigInt ns
  const latestResult = new Map(); // `${lineItemId}\n${userId}` -> score
  const accessTokens = new Map(); // token -> { scopes:Set, expiresAt(ms) }
  const usedAssertionJtis = new Set();
  const usedDeepLinkNonces = new Set();
  const scores = [];
  const deepLinks = [];
  const requests = [];
  const authRequests = [];
  let lastPosted = null;
  let downMode = null;
  let lineItemSeq = 0;
  let resourceLinkSeq = 0;
  let tokensIssued = 0;
  let tokenRequestsSeen = 0;

  let base = ''; // set once listening
  let issuer = '';
  const contextPath = (prefix, contextId) => `${base}/${prefix}/${encodeURIComponent(contextId)}`;
  const lineItemsUrl = (contextId) => `${contextPath('ags', contextId)}/lineitems`;
  const membershipsUrl = (contextId) => `${contextPath('nrps', contextId)}/memberships`;

  function normalizeMember(m) {
    const userId = m.user_id ?? m.sub;
    if (!userId) throw new TypeError('member needs user_id (or sub)');
    const out = { status: m.status || 'Active', user_id: String(userId), roles: m.roles || [ROLES.LEARNER] };
    for (const k of ['name', 'given_name', 'family_name', 'email', 'picture', 'lis_person_sourcedid']) {
      if (m[k] !== undefined) out[k] = m[k];
    }
    return out;
  }

  function validateLineItemBody(body) {
    if (typeof body.label !== 'string' || body.label.trim() === '') throw new HttpError(400, 'line item label is required');
    if (typeof body.scoreMaximum !== 'number' || !Number.isFinite(body.scoreMaximum) || body.scoreMaximum <= 0) {
      throw new HttpError(400, 'line item scoreMaximum must be a number > 0');
    }
    for (const k of ['resourceId', 'tag', 'resourceLinkId']) {
      if (body[k] !== undefined && typeof body[k] !== 'string') throw new HttpError(400, `line item ${k} must be a string`);
    }
    for (const k of ['startDateTime', 'endDateTime']) {
      if (body[k] !== undefined && parseTimestamp(body[k], false) === null) throw new HttpError(400, `line item ${k} must be ISO 8601`);
    }
    if (body.gradesReleased !== undefined && typeof body.gradesReleased !== 'boolean') {
      throw new HttpError(400, 'line item gradesReleased must be a boolean');
    }
    const item = { label: body.label, scoreMaximum: body.scoreMaximum };
    for (const k of ['resourceId', 'tag', 'resourceLinkId', 'startDateTime', 'endDateTime', 'gradesReleased']) {
      if (body[k] !== undefined) item[k] = body[k];
    }
    return item;
  }

  function createLineItem(contextId, fields) {
    const id = `${lineItemsUrl(contextId)}/${++lineItemSeq}`;
    const item = { id, ...fields };
    lineItems.set(id, item);
    lineItemContext.set(id, contextId);
    return item;
  }

  // --- id_token construction (LTI Core 1.3 "Required message claims" and "Optional message claims") ---
  function buildClaims(launch, nonce) {
    const now = nowSeconds();
    const { user, context } = launch;
    const claims = {
      iss: issuer,
      aud: clientId,
      azp: clientId,
      sub: user.sub,
      exp: now + 300,
      iat: now,
      nonce,
      [CLAIMS.MESSAGE_TYPE]: launch.messageType,
      [CLAIMS.VERSION]: '1.3.0',
      [CLAIMS.DEPLOYMENT_ID]: deploymentId,
      [CLAIMS.TARGET_LINK_URI]: launch.targetLinkUri,
      [CLAIMS.ROLES]: launch.roles,
      [CLAIMS.CONTEXT]: {
        id: context.id,
        label: context.label,
        title: context.title,
        type: context.type || ['http://purl.imsglobal.org/vocab/lis/v2/course#CourseOffering'],
      },
      [CLAIMS.TOOL_PLATFORM]: {
        guid: `maglev-test-platform-${host}`,
        name: 'Maglev LTI Test Platform',
        product_family_code: 'maglev-lti-test-platform',
        version: '1.0',
        contact_email: 'platform@example.invalid',
      },
      [CLAIMS.LAUNCH_PRESENTATION]: {
        document_target: 'iframe',
        locale: 'en-US',
        return_url: `${base}/return`,
      },
    };
    // OpenID Connect standard claims of the user (LTI Core 1.3 "User identity claims").
    for (const k of ['name', 'given_name', 'family_name', 'email', 'locale', 'picture']) {
      if (user[k] !== undefined) claims[k] = user[k];
    }
    if (launch.messageType === 'LtiResourceLinkRequest') {
      claims[CLAIMS.RESOURCE_LINK] = { id: launch.resourceLink.id, title: launch.resourceLink.title };
      if (launch.resourceLink.description !== undefined) claims[CLAIMS.RESOURCE_LINK].description = launch.resourceLink.description;
    }
    if (launch.custom) claims[CLAIMS.CUSTOM] = launch.custom;
    if (launch.nrps) {
      // NRPS 2.0 "Names and Role Provisioning Service claim".
      claims[CLAIMS.NRPS] = { context_memberships_url: membershipsUrl(context.id), service_versions: ['2.0'] };
    }
    if (launch.ags) {
      // AGS 2.0 "Assignment and Grade Service claim".
      const ags = { scope: launch.agsScopes, lineitems: lineItemsUrl(context.id) };
      if (launch.lineItemUrl) ags.lineitem = launch.lineItemUrl;
      claims[CLAIMS.AGS] = ags;
    }
    if (launch.messageType === 'LtiDeepLinkingRequest') {
      // Deep Linking 2.0 "Deep linking settings".
      claims[CLAIMS.DL_SETTINGS] = launch.deepLinkingSettings;
    }
    if (launch.extraClaims) Object.assign(claims, launch.extraClaims);

    // Claim-level tampering.
    switch (launch.tamper) {
      case 'wrong-aud': claims.aud = `not-${clientId}`; claims.azp = `not-${clientId}`; break;
      case 'expired': claims.exp = now - 600; claims.iat = now - 1200; break;
      case 'unknown-deployment': claims[CLAIMS.DEPLOYMENT_ID] = 'unknown-deployment-999'; break;
      case 'missing-roles': delete claims[CLAIMS.ROLES]; break;
      case 'missing-version': delete claims[CLAIMS.VERSION]; break;
      case 'wrong-nonce': claims.nonce = randomId('wrong-nonce'); break;
      default: break;
    }
    return claims;
  }

  async function signRS256(claims, key) {
    return new SignJWT(claims).setProtectedHeader({ alg: 'RS256', typ: 'JWT', kid: key.kid }).sign(key.privateKey);
  }

  async function signIdToken(claims, tamper) {
    const key = keys.get(activeKid);
    switch (tamper) {
      case 'bad-signature': {
        // A correctly formed RS256 token whose signature bytes were altered.
        const [h, p, s] = (await signRS256(claims, key)).split('.');
        const sig = base64url.decode(s);
        for (let i = 0; i < 8; i++) sig[i] ^= 0xff;
        return `${h}.${p}.${base64url.encode(sig)}`;
      }
      case 'alg-none':
        // RFC 7519 §6 unsecured JWT: header {"alg":"none"}, empty signature.
        return new UnsecuredJWT(claims).encode();
      case 'hs256-public-key': {
        // The classic algorithm-confusion attack: HS256 with the platform's
        // public key PEM text as the HMAC secret. Built by hand on purpose.
        const enc = (obj) => Buffer.from(JSON.stringify(obj)).toString('base64url');
        const signingInput = `${enc({ alg: 'HS256', typ: 'JWT', kid: key.kid })}.${enc(claims)}`;
        const mac = crypto.createHmac('sha256', key.spki).update(signingInput).digest('base64url');
        return `${signingInput}.${mac}`;
      }
      case 'unknown-kid':
        // Validly signed, but with a key that the platform's JWKS does not contain.
        return signRS256(claims, strayKey);
      default:
        return signRS256(claims, key);
    }
  }

  // ---------------------------------------------------------------------------
  // Endpoint handlers
  // ---------------------------------------------------------------------------

  // GET /jwks — Security Framework "Key Set URL".
  function handleJwks(req, res) {
    sendJson(res, 200, { keys: [...keys.values()].map((k) => k.jwk) }, 'application/json', { 'Cache-Control': 'no-cache' });
  }

  // GET|POST /auth — Security Framework "OpenID Connect Launch Flow":
  // "Authentication Request" validation and "Authentication Response" (form_post).
  async function handleAuth(req, res, url) {
    let params;
    if (req.method === 'GET') params = url.searchParams;
    else if (req.method === 'POST') params = await readForm(req);
    else throw new HttpError(405, 'method not allowed', { headers: { Allow: 'GET, POST' } });
    const p = Object.fromEntries(params);
    authRequests.push(p);

    const scopes = String(p.scope || '').split(' ').filter(Boolean);
    if (!scopes.includes('openid')) throw new HttpError(400, 'invalid_scope: scope must be openid');
    if (p.response_type !== 'id_token') throw new HttpError(400, 'unsupported_response_type: response_type must be id_token');
    if (p.response_mode !== 'form_post') throw new HttpError(400, 'invalid_request: response_mode must be form_post');
    if (p.prompt !== 'none') throw new HttpError(400, 'invalid_request: prompt must be none');
    if (p.client_id !== clientId) throw new HttpError(400, `unauthorized_client: unknown client_id "${p.client_id || ''}"`);
    if (!p.redirect_uri) throw new HttpError(400, 'invalid_request: redirect_uri is required');
    let redirect;
    try { redirect = new URL(p.redirect_uri); } catch { throw new HttpError(400, 'invalid_request: redirect_uri is not a URL'); }
    const toolPath = toolBaseUrl.pathname.replace(/\/?$/, '/');
    if (redirect.origin !== toolBaseUrl.origin || !(`${redirect.pathname}/`).startsWith(toolPath)) {
      throw new HttpError(400, `invalid_request: redirect_uri ${p.redirect_uri} is not registered for this tool (${toolBaseStr})`);
    }
    if (!p.login_hint) throw new HttpError(400, 'invalid_request: login_hint is required');
    if (!p.nonce) throw new HttpError(400, 'invalid_request: nonce is required');
    if (!p.state) throw new HttpError(400, 'invalid_request: state is required');

    let launch = p.lti_message_hint ? launches.get(p.lti_message_hint) : undefined;
    if (p.lti_message_hint && !launch) throw new HttpError(400, 'invalid_request: unknown lti_message_hint');
    if (!launch) launch = [...launches.values()].reverse().find((l) => l.loginHint === p.login_hint);
    if (!launch) throw new HttpError(400, 'login_required: no pending launch for this login_hint');
    if (launch.loginHint !== p.login_hint) throw new HttpError(400, 'login_required: login_hint does not match the launch');

    const idToken = await signIdToken(buildClaims(launch, p.nonce), launch.tamper);
    lastPosted = { id_token: idToken, state: p.state, redirect_uri: p.redirect_uri };

    const html = `<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>Launching…</title></head>
<body>
<form method="post" action="${escapeHtml(p.redirect_uri)}" enctype="application/x-www-form-urlencoded">
<input type="hidden" name="id_token" value="${escapeHtml(idToken)}">
<input type="hidden" name="state" value="${escapeHtml(p.state)}">
<noscript><button type="submit">Continue</button></noscript>
</form>
<script>document.forms[0].submit();</script>
</body></html>
`;
    sendHtml(res, 200, html);
  }

  // POST /token — Security Framework "Using JSON Web Tokens with OAuth 2.0
  // Client Credentials Grant" (RFC 6749 §4.4 with RFC 7523 §2.2 client assertion).
  async function handleToken(req, res) {
    if (req.method !== 'POST') throw new HttpError(405, 'method not allowed', { headers: { Allow: 'POST' } });
    tokenRequestsSeen++;
    const oauthError = (status, error, description) =>
      new HttpError(status, description, { json: { error, error_description: description } });
    let form;
    try { form = await readForm(req); } catch (e) { throw oauthError(400, 'invalid_request', e.message); }
    if (form.get('grant_type') !== 'client_credentials') {
      throw oauthError(400, 'unsupported_grant_type', 'grant_type must be client_credentials');
    }
    if (form.get('client_assertion_type') !== CLIENT_ASSERTION_TYPE) {
      throw oauthError(400, 'invalid_request', `client_assertion_type must be ${CLIENT_ASSERTION_TYPE}`);
    }
    const assertion = form.get('client_assertion');
    if (!assertion) throw oauthError(400, 'invalid_request', 'client_assertion is required');

    // RFC 7523 §3: iss and sub are the client_id, aud the token endpoint, exp required, jti single-use.
    let payload;
    try {
      ({ payload } = await jwtVerify(assertion, toolJwks, {
        algorithms: ['RS256'],
        issuer: clientId,
        subject: clientId,
        audience: `${base}/token`,
        requiredClaims: ['exp', 'iat', 'jti'],
        clockTolerance: 5,
      }));
    } catch (e) {
      throw oauthError(401, 'invalid_client', `client assertion refused: ${e.code || e.name}: ${e.message}`);
    }
    if (usedAssertionJtis.has(payload.jti)) throw oauthError(401, 'invalid_client', 'client assertion jti was already used');
    usedAssertionJtis.add(payload.jti);

    const requested = String(form.get('scope') || '').split(' ').filter(Boolean);
    if (requested.length === 0) throw oauthError(400, 'invalid_scope', 'scope is required');
    const granted = [...new Set(requested.filter((s) => SUPPORTED_SCOPES.has(s)))];
    if (granted.length === 0) throw oauthError(400, 'invalid_scope', 'none of the requested scopes is supported');

    const accessToken = crypto.randomBytes(24).toString('base64url');
    accessTokens.set(accessToken, { scopes: new Set(granted), expiresAt: Date.now() + tokenTtlSeconds * 1000 });
    tokensIssued++;
    sendJson(res, 200, { access_token: accessToken, token_type: 'Bearer', expires_in: tokenTtlSeconds, scope: granted.join(' ') },
      'application/json', { Pragma: 'no-cache' });
  }

  /** RFC 6750 bearer token check: the token must hold one of `anyOf` scopes. */
  function authorize(req, anyOf) {
    const m = /^Bearer\s+(\S+)$/i.exec(String(req.headers.authorization || ''));
    if (!m) {
      throw new HttpError(401, 'missing bearer token', { headers: { 'WWW-Authenticate': 'Bearer realm="lti"' } });
    }
    const rec = accessTokens.get(m[1]);
    if (!rec || rec.expiresAt <= Date.now()) {
      throw new HttpError(401, 'invalid or expired access token',
        { headers: { 'WWW-Authenticate': 'Bearer realm="lti", error="invalid_token"' } });
    }
    if (!anyOf.some((s) => rec.scopes.has(s))) {
      throw new HttpError(403, `access token lacks scope ${anyOf.join(' or ')}`,
        { headers: { 'WWW-Authenticate': `Bearer realm="lti", error="insufficient_scope", scope="${anyOf.join(' ')}"` } });
    }
    return rec;
  }

  function requireAccept(req, mediaType) {
    if (!accepts(req, mediaType, strictAccept)) {
      throw new HttpError(406, `Accept must include ${mediaType} (got "${req.headers.accept || ''}")`);
    }
  }

  // GET /nrps/{contextId}/memberships — NRPS 2.0 "Membership container media type",
  // "Limit query parameter" (paging with Link rel="next"), "Role query parameter".
  function handleNrps(req, res, url, contextId) {
    if (req.method !== 'GET') throw new HttpError(405, 'method not allowed', { headers: { Allow: 'GET' } });
    authorize(req, [SCOPES.NRPS]);
    requireAccept(req, MEDIA.NRPS_CONTAINER);
    if (!contexts.has(contextId) && !members.has(contextId)) throw new HttpError(404, `unknown context ${contextId}`);
    const ctx = contexts.get(contextId) || { id: contextId };
    let list = members.get(contextId) || [];
    const role = url.searchParams.get('role');
    if (role) {
      list = list.filter((m) => m.roles.some((r) => r === role || r.endsWith(`#${role}`)));
    }
    const { items, headers } = pageOf(list, url, nrpsPageSize);
    sendJson(res, 200, {
      id: url.href,
      context: { id: ctx.id, label: ctx.label, title: ctx.title },
      members: items,
    }, MEDIA.NRPS_CONTAINER, headers);
  }

  // /ags/{contextId}/lineitems[...] — AGS 2.0 "Line item service", "Result service", "Score publish service".
  async function handleAgs(req, res, url, contextId, rest) {
    const containerUrl = lineItemsUrl(contextId);
    if (rest.length === 0) {
      if (req.method === 'GET') {
        // Line item container GET with filters resource_link_id, resource_id, tag.
        authorize(req, [SCOPES.LINEITEM, SCOPES.LINEITEM_READONLY]);
        requireAccept(req, MEDIA.LINEITEM_CONTAINER);
        let list = [...lineItems.values()].filter((li) => lineItemContext.get(li.id) === contextId);
        const filters = { resource_link_id: 'resourceLinkId', resource_id: 'resourceId', tag: 'tag' };
        for (const [param, field] of Object.entries(filters)) {
          const v = url.searchParams.get(param);
          if (v !== null) list = list.filter((li) => li[field] === v);
        }
        const { items, headers } = pageOf(list, url, 100);
        return sendJson(res, 200, items, MEDIA.LINEITEM_CONTAINER, headers);
      }
      if (req.method === 'POST') {
        // Line item container POST: create a line item.
        authorize(req, [SCOPES.LINEITEM]);
        const body = await readJson(req, MEDIA.LINEITEM);
        const item = createLineItem(contextId, validateLineItemBody(body));
        return sendJson(res, 201, item, MEDIA.LINEITEM, { Location: item.id });
      }
      throw new HttpError(405, 'method not allowed', { headers: { Allow: 'GET, POST' } });
    }

    const id = `${containerUrl}/${rest[0]}`;
    const item = lineItems.get(id);
    if (!item || lineItemContext.get(id) !== contextId) throw new HttpError(404, `no line item ${id}`);

    if (rest.length === 1) {
      if (req.method === 'GET') {
        authorize(req, [SCOPES.LINEITEM, SCOPES.LINEITEM_READONLY]);
        requireAccept(req, MEDIA.LINEITEM);
        return sendJson(res, 200, item, MEDIA.LINEITEM);
      }
      if (req.method === 'PUT') {
        // Update: the tool sends the whole line item; the id may not change.
        authorize(req, [SCOPES.LINEITEM]);
        const body = await readJson(req, MEDIA.LINEITEM);
        if (body.id !== undefined && body.id !== id) throw new HttpError(400, 'line item id does not match the URL');
        const updated = { id, ...validateLineItemBody(body) };
        lineItems.set(id, updated);
        return sendJson(res, 200, updated, MEDIA.LINEITEM);
      }
      if (req.method === 'DELETE') {
        authorize(req, [SCOPES.LINEITEM]);
        lineItems.delete(id);
        lineItemContext.delete(id);
        for (const k of [...lastScoreTs.keys()]) if (k.startsWith(`${id}\n`)) { lastScoreTs.delete(k); latestResult.delete(k); }
        return send(res, 204, null);
      }
      throw new HttpError(405, 'method not allowed', { headers: { Allow: 'GET, PUT, DELETE' } });
    }

    if (rest.length === 2 && rest[1] === 'scores') {
      // Score publish service: POST {lineitem}/scores.
      if (req.method !== 'POST') throw new HttpError(405, 'method not allowed', { headers: { Allow: 'POST' } });
      authorize(req, [SCOPES.SCORE]);
      const body = await readJson(req, MEDIA.SCORE);
      if (typeof body.userId !== 'string' || body.userId === '') throw new HttpError(400, 'score userId is required');
      const ts = parseTimestamp(body.timestamp, requireSubSecondTimestamps);
      if (ts === null) {
        throw new HttpError(400, `score timestamp must be ISO 8601${requireSubSecondTimestamps ? ' with sub-second precision' : ''}`);
      }
      if (!ACTIVITY_PROGRESS.has(body.activityProgress)) throw new HttpError(400, 'score activityProgress is missing or invalid');
      if (!GRADING_PROGRESS.has(body.gradingProgress)) throw new HttpError(400, 'score gradingProgress is missing or invalid');
      if (body.scoreGiven !== undefined && body.scoreGiven !== null) {
        if (typeof body.scoreGiven !== 'number' || !Number.isFinite(body.scoreGiven) || body.scoreGiven < 0) {
          throw new HttpError(400, 'score scoreGiven must be a number >= 0');
        }
        if (typeof body.scoreMaximum !== 'number' || !Number.isFinite(body.scoreMaximum) || body.scoreMaximum <= 0) {
          throw new HttpError(400, 'score scoreMaximum must be a number > 0 when scoreGiven is present');
        }
      } else if (body.scoreMaximum !== undefined &&
        (typeof body.scoreMaximum !== 'number' || !(body.scoreMaximum > 0))) {
        throw new HttpError(400, 'score scoreMaximum must be a number > 0');
      }
      if (body.comment !== undefined && body.comment !== null && typeof body.comment !== 'string') {
        throw new HttpError(400, 'score comment must be a string');
      }
      // Scores of one (line item, user) must come with ever newer timestamps;
      // a score not newer than the last one recorded is refused.
      const key = `${id}\n${body.userId}`;
      const last = lastScoreTs.get(key);
      if (last !== undefined && ts <= last) {
        throw new HttpError(409, `stale score: timestamp ${body.timestamp} is not newer than the last recorded for this user and line item`);
      }
      lastScoreTs.set(key, ts);
      const score = { lineItemId: id, ...body };
      scores.push(score);
      latestResult.set(key, score);
      return send(res, 204, null);
    }

    if (rest.length === 2 && rest[1] === 'results') {
      // Result service: GET {lineitem}/results, the current result of each user.
      if (req.method !== 'GET') throw new HttpError(405, 'method not allowed', { headers: { Allow: 'GET' } });
      authorize(req, [SCOPES.RESULT_READONLY]);
      requireAccept(req, MEDIA.RESULT_CONTAINER);
      let list = [...latestResult.values()].filter((s) => s.lineItemId === id);
      const userId = url.searchParams.get('user_id');
      if (userId !== null) list = list.filter((s) => s.userId === userId);
      const results = list.map((s) => {
        const r = { id: `${id}/results/${encodeURIComponent(s.userId)}`, scoreOf: id, userId: s.userId };
        if (typeof s.scoreGiven === 'number') { r.resultScore = s.scoreGiven; r.resultMaximum = s.scoreMaximum; }
        if (s.comment) r.comment = s.comment;
        return r;
      });
      const { items, headers } = pageOf(results, url, 100);
      return sendJson(res, 200, items, MEDIA.RESULT_CONTAINER, headers);
    }
    throw new HttpError(404, 'not found');
  }

  // POST /deeplink/return — Deep Linking 2.0 "Deep linking response message".
  async function handleDeepLinkReturn(req, res) {
    if (req.method !== 'POST') throw new HttpError(405, 'method not allowed', { headers: { Allow: 'POST' } });
    const form = await readForm(req);
    const jwt = form.get('JWT');
    if (!jwt) throw new HttpError(400, 'form field JWT is required');
    let payload;
    try {
      ({ payload } = await jwtVerify(jwt, toolJwks, {
        algorithms: ['RS256'],
        issuer: clientId,
        audience: issuer,
        requiredClaims: ['exp', 'iat', 'nonce'],
        clockTolerance: 5,
      }));
    } catch (e) {
      throw new HttpError(400, `deep linking response refused: ${e.code || e.name}: ${e.message}`);
    }
    if (payload[CLAIMS.MESSAGE_TYPE] !== 'LtiDeepLinkingResponse') throw new HttpError(400, 'message_type must be LtiDeepLinkingResponse');
    if (payload[CLAIMS.VERSION] !== '1.3.0') throw new HttpError(400, 'version must be 1.3.0');
    if (payload[CLAIMS.DEPLOYMENT_ID] !== deploymentId) throw new HttpError(400, 'unknown deployment_id');
    if (usedDeepLinkNonces.has(payload.nonce)) throw new HttpError(400, 'nonce was already used (replayed response)');
    usedDeepLinkNonces.add(payload.nonce);

    const contentItems = payload[CLAIMS.DL_CONTENT_ITEMS] ?? [];
    if (!Array.isArray(contentItems)) throw new HttpError(400, 'content_items must be an array');
    for (const ci of contentItems) {
      if (!ci || typeof ci !== 'object' || typeof ci.type !== 'string') throw new HttpError(400, 'each content item needs a type');
    }

    // The "data" of the request settings must come back unchanged; it also tells which request this answers.
    const data = payload[CLAIMS.DL_DATA];
    const dlLaunches = [...launches.values()].filter((l) => l.messageType === 'LtiDeepLinkingRequest').reverse();
    let request;
    if (data !== undefined) {
      request = dlLaunches.find((l) => l.deepLinkingSettings.data === data);
      if (!request) throw new HttpError(400, 'data does not match any deep linking request');
    } else {
      request = dlLaunches.find((l) => l.deepLinkingSettings.data === undefined);
      if (!request) throw new HttpError(400, 'data is missing (the deep linking request carried data)');
    }
    const contextId = request.context.id;

    // What a platform does with the items: each ltiResourceLink becomes a resource link,
    // and a `lineItem` on it creates a line item coupled to that link.
    const resourceLinks = [];
    for (const ci of contentItems) {
      if (ci.type !== 'ltiResourceLink') continue;
      const rl = { id: `dl-rl-${++resourceLinkSeq}`, title: ci.title, url: ci.url, custom: ci.custom, contentItem: ci };
      if (ci.lineItem !== undefined) {
        const li = ci.lineItem;
        if (!li || typeof li !== 'object' || typeof li.scoreMaximum !== 'number' || !(li.scoreMaximum > 0)) {
          throw new HttpError(400, 'content item lineItem.scoreMaximum must be a number > 0');
        }
        const fields = { label: li.label || ci.title || 'Untitled', scoreMaximum: li.scoreMaximum, resourceLinkId: rl.id };
        if (li.resourceId !== undefined) fields.resourceId = String(li.resourceId);
        if (li.tag !== undefined) fields.tag = String(li.tag);
        rl.lineItemId = createLineItem(contextId, fields).id;
      }
      resourceLinks.push(rl);
    }

    deepLinks.push({
      contentItems,
      data,
      msg: payload[CLAIMS.DL_MSG],
      log: payload[CLAIMS.DL_LOG],
      errormsg: payload[CLAIMS.DL_ERRORMSG],
      errorlog: payload[CLAIMS.DL_ERRORLOG],
      contextId,
      resourceLinks,
      payload,
    });
    sendHtml(res, 200, `<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>Deep link received</title></head>
<body><h1>Deep link received</h1><p>${contentItems.length} content item(s).</p>
${payload[CLAIMS.DL_MSG] ? `<p class="msg">${escapeHtml(payload[CLAIMS.DL_MSG])}</p>` : ''}
</body></html>
`);
  }

  // ---------------------------------------------------------------------------
  // Router
  // ---------------------------------------------------------------------------

  async function route(req, res) {
    const url = new URL(req.url, base);
    const path = url.pathname;
    const parts = path.split('/').filter(Boolean).map((s) => decodeURIComponent(s));
    const isService = path === '/token' || parts[0] === 'nrps' || parts[0] === 'ags';

    // Fault injection on the service endpoints (token, NRPS, AGS).
    if (isService && downMode) {
      if (downMode === 'refuse') {
        requests.push({ method: req.method, path, status: 'refused' });
        req.socket.destroy();
        return;
      }
      req.resume();
      if (downMode === '503') return sendText(res, 503, 'service unavailable (fault injected)');
      if (downMode === '429') return sendText(res, 429, 'too many requests (fault injected)', { 'Retry-After': '1' });
    }

    if (path === '/jwks' && req.method === 'GET') return handleJwks(req, res);
    if (path === '/auth') return handleAuth(req, res, url);
    if (path === '/token') return handleToken(req, res);
    if (path === '/deeplink/return') return handleDeepLinkReturn(req, res);
    if (parts[0] === 'nrps' && parts.length === 3 && parts[2] === 'memberships') return handleNrps(req, res, url, parts[1]);
    if (parts[0] === 'ags' && parts.length >= 3 && parts[2] === 'lineitems' && parts.length <= 5) {
      return handleAgs(req, res, url, parts[1], parts.slice(3));
    }
    if (path === '/course-frame' && req.method === 'GET') {
      // An LMS course page that shows the tool inside an iframe (how most LMSs embed a tool):
      // the tool's page is then a third-party frame under this site.
      const src = url.searchParams.get('src') || '';
      if (!/^https?:\/\//.test(src)) throw new HttpError(400, 'src must be an http(s) URL');
      return sendHtml(res, 200, `<!DOCTYPE html><html><head><meta charset="utf-8"><title>LMS course</title></head>
<body><h1>LMS course page</h1><iframe id="tool" title="maglev-lab" src="${escapeHtml(src)}" width="1200" height="800"
 allow="clipboard-write"></iframe></body></html>
`);
    }
    if (path === '/return' && req.method === 'GET') {
      // launch_presentation.return_url: where the tool may send the user back.
      return sendHtml(res, 200, '<!DOCTYPE html><html><body><h1>Back at the platform</h1></body></html>\n');
    }
    throw new HttpError(404, `not found: ${req.method} ${path}`);
  }

  const server = http.createServer((req, res) => {
    const path = (req.url || '/').split('?')[0];
    const query = (req.url || '').includes('?') ? req.url.slice(req.url.indexOf('?')) : '';
    res.on('finish', () => requests.push({ method: req.method, path, query, status: res.statusCode }));
    route(req, res).catch((err) => {
      if (res.headersSent) { res.destroy(); return; }
      if (err instanceof HttpError) {
        if (err.json) sendJson(res, err.status, err.json, 'application/json', err.headers);
        else sendText(res, err.status, err.message, err.headers);
      } else {
        sendText(res, 500, `internal error: ${err && err.stack ? err.stack : err}`);
      }
    });
  });

  await new Promise((resolve, reject) => {
    server.once('error', reject);
    server.listen(port, host, () => { server.off('error', reject); resolve(); });
  });
  base = `http://${host}:${server.address().port}`;
  issuer = options.issuer || base;

  // ---------------------------------------------------------------------------
  // The object handed to tests
  // ---------------------------------------------------------------------------

  const platform = {
    /** Base URL, e.g. http://127.0.0.2:40123 */
    base,
    /** The iss of the id_tokens (default: base). */
    issuer,
    clientId,
    deploymentId,
    /** Platform endpoints to configure in the tool. */
    jwksUrl: `${base}/jwks`,
    authUrl: `${base}/auth`,
    tokenUrl: `${base}/token`,
    deepLinkReturnUrl: `${base}/deeplink/return`,
    /** An LMS page that shows `src` (a launch's loginUrl) in an iframe. */
    framePage: (src) => `${base}/course-frame?src=${encodeURIComponent(src)}`,
    /** Every score accepted, in order: { lineItemId, ...score body }. */
    scores,
    /** Line item id (URL) -> line item JSON. */
    lineItems,
    /** Every deep linking response accepted: { contentItems, data, msg, log, errormsg, errorlog, contextId, resourceLinks, payload }. */
    deepLinks,
    /** Log of every request: { method, path, query, status } (status 'refused' in fault mode 'refuse'). */
    requests,
    /** Parameters of every authentication request received at /auth. */
    authRequests,
    /** Number of access tokens issued by /token. */
    get tokenRequests() { return tokensIssued; },
    /** Number of requests that reached /token handling (issued or refused; not counting fault-mode answers). */
    get tokenRequestsSeen() { return tokenRequestsSeen; },
    /** kid of the key that signs id_tokens now. */
    get kid() { return activeKid; },
    /** The public JWKS, as served at /jwks. */
    jwks() { return { keys: [...keys.values()].map((k) => k.jwk) }; },
    /** The active key's public key as SPKI PEM text. */
    publicKeyPem() { return keys.get(activeKid).spki; },

    /** Add a new signing key (both stay published) and sign with it from now on; returns its kid. */
    async rotateKey() {
      const k = await makeKey();
      keys.set(k.kid, k);
      activeKid = k.kid;
      return k.kid;
    },
    /** Sign with an already published key. */
    useKid(kid) {
      if (!keys.has(kid)) throw new Error(`unknown kid ${kid}`);
      activeKid = kid;
    },
    /** Stop publishing a key (not the active one). */
    retireKey(kid) {
      if (kid === activeKid) throw new Error('cannot retire the active key');
      keys.delete(kid);
    },

    /** Fault injection for token/NRPS/AGS: null | '503' | '429' | 'refuse'. */
    setDown(mode) {
      if (!DOWN_MODES.includes(mode)) throw new Error(`setDown: unknown mode ${mode}`);
      downMode = mode;
    },
    /** Invalidate every access token issued so far (to test a tool's token refresh). */
    expireTokens() { accessTokens.clear(); },

    /** Set the roster of a context for NRPS: members [{user_id|sub, name, given_name, family_name, email, roles, status}]. */
    setMembers(contextId, list) {
      members.set(String(contextId), list.map(normalizeMember));
      if (!contexts.has(String(contextId))) contexts.set(String(contextId), { id: String(contextId) });
    },
    /** Create a line item directly (as an instructor would in the gradebook); returns it. */
    addLineItem(contextId, fields) {
      return createLineItem(String(contextId), validateLineItemBody(fields));
    },

    /**
     * Prepare a launch (LTI Core 1.3 / Security Framework "Third-party initiated login").
     * Returns { loginUrl, loginHint, ltiMessageHint }; send the browser to loginUrl.
     *
     * Options: user {sub, name, given_name, family_name, email}, roles [URIs], context {id,label,title},
     * resourceLink {id,title}, messageType ('LtiResourceLinkRequest' | 'LtiDeepLinkingRequest'),
     * targetLinkUri, deepLinking (settings merged over the defaults), tamper (one of TAMPER_MODES),
     * custom (object), lineItem (URL string, or {label, scoreMaximum, tag, resourceId} to create one
     * for the resource link and put it in the AGS claim), ags=true, nrps=true, agsScopes, extraClaims.
     */
    prepareLaunch(opts = {}) {
      const {
        user = { sub: 'user-1', name: 'Ada Lovelace', given_name: 'Ada', family_name: 'Lovelace', email: 'ada@example.invalid' },
        roles = [ROLES.LEARNER],
        context = { id: 'ctx-1', label: 'MAG101', title: 'Magnetic Levitation Lab' },
        resourceLink = { id: 'rl-1', title: 'Lab 1' },
        messageType = 'LtiResourceLinkRequest',
        targetLinkUri = toolLaunchUrl,
        deepLinking,
        tamper,
        custom,
        lineItem,
        ags = true,
        nrps = true,
        agsScopes = [SCOPES.LINEITEM, SCOPES.LINEITEM_READONLY, SCOPES.RESULT_READONLY, SCOPES.SCORE],
        extraClaims,
      } = opts;
      if (tamper !== undefined && tamper !== null && !TAMPER_MODES.includes(tamper)) {
        throw new Error(`prepareLaunch: unknown tamper mode ${tamper}`);
      }
      if (!['LtiResourceLinkRequest', 'LtiDeepLinkingRequest'].includes(messageType)) {
        throw new Error(`prepareLaunch: unsupported messageType ${messageType}`);
      }
      if (!user || !user.sub) throw new Error('prepareLaunch: user.sub is required');
      if (!context || !context.id) throw new Error('prepareLaunch: context.id is required');
      const ctx = { id: String(context.id), label: context.label, title: context.title, type: context.type };
      contexts.set(ctx.id, { id: ctx.id, label: ctx.label, title: ctx.title });

      let lineItemUrl;
      if (typeof lineItem === 'string') lineItemUrl = lineItem;
      else if (lineItem && typeof lineItem === 'object') {
        lineItemUrl = createLineItem(ctx.id, validateLineItemBody(
          { resourceLinkId: resourceLink && resourceLink.id, ...lineItem })).id;
      }

      const launch = {
        loginHint: randomId('lh'),
        ltiMessageHint: randomId('mh'),
        user: { ...user },
        roles: [...roles],
        context: ctx,
        resourceLink: resourceLink ? { ...resourceLink } : undefined,
        messageType,
        targetLinkUri,
        tamper: tamper || undefined,
        custom,
        ags,
        agsScopes,
        nrps,
        lineItemUrl,
        extraClaims,
      };
      if (messageType === 'LtiResourceLinkRequest' && !(launch.resourceLink && launch.resourceLink.id)) {
        throw new Error('prepareLaunch: resourceLink.id is required for LtiResourceLinkRequest');
      }
      if (messageType === 'LtiDeepLinkingRequest') {
        launch.deepLinkingSettings = {
          deep_link_return_url: `${base}/deeplink/return`,
          accept_types: ['ltiResourceLink'],
          accept_presentation_document_targets: ['iframe', 'window'],
          accept_multiple: true,
          auto_create: true,
          ...(deepLinking || {}),
        };
      }
      launches.set(launch.ltiMessageHint, launch);

      const q = new URLSearchParams({
        iss: issuer,
        login_hint: launch.loginHint,
        target_link_uri: targetLinkUri,
        lti_message_hint: launch.ltiMessageHint,
        client_id: clientId,
        lti_deployment_id: deploymentId,
      });
      return { loginUrl: `${toolLoginUrl}?${q}`, loginHint: launch.loginHint, ltiMessageHint: launch.ltiMessageHint };
    },

    /** The last id_token and state that /auth posted to the tool, to POST them again. */
    replayLast() {
      if (!lastPosted) throw new Error('replayLast: nothing was posted yet');
      return { id_token: lastPosted.id_token, state: lastPosted.state, redirect_uri: lastPosted.redirect_uri };
    },

    /** Stop the server (drops open connections). */
    async close() {
      server.closeAllConnections();
      await new Promise((resolve) => server.close(() => resolve()));
    },
  };
  return platform;
}
