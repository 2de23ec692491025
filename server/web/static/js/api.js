// The one request funnel of the page: Bearer token from sessionStorage (never a cookie),
// problem+json errors as ApiError, 401 as an "oil:unauthorized" event (detail.expired: the
// token has expired rather than being unknown or revoked), ETag revalidation.

const KEY = "oil.token";
/** The problem type of a 401 for an expired token (server/problems.py). */
export const TOKEN_EXPIRED = "urn:oil:problem:token-expired";

export const getToken = () => sessionStorage.getItem(KEY);
export const setToken = (token) => sessionStorage.setItem(KEY, token);
export const clearToken = () => sessionStorage.removeItem(KEY);

export class ApiError extends Error {
  constructor(status, problem) {
    const detail = problem && typeof problem === "object" ? problem.detail : String(problem);
    super(`${status}: ${detail || "request failed"}`);
    this.status = status;
    this.problem = problem;
  }

  /** A 401 for an expired token (a new one is needed), not an unknown or revoked one. */
  get expired() {
    return this.status === 401 && this.problem?.type === TOKEN_EXPIRED;
  }
}

/** Last ETag and body per URL, for requests made with {revalidate: true}. */
const etags = new Map();

/**
 * A request to the OIL API on this origin.
 * @param {string} path  absolute path with query, e.g. "/v1/me"
 * @param {{method?: string, json?: unknown, body?: BodyInit, contentType?: string,
 *          revalidate?: boolean}} [opts]
 * @returns {Promise<any>} the parsed JSON body (the cached one on 304)
 */
export async function api(path, opts = {}) {
  const headers = { Accept: "application/json, application/geo+json, application/problem+json" };
  const token = getToken();
  if (token) headers.Authorization = `Bearer ${token}`;
  let body = opts.body;
  if (opts.json !== undefined) {
    headers["Content-Type"] = "application/json";
    body = JSON.stringify(opts.json);
  } else if (opts.contentType) {
    headers["Content-Type"] = opts.contentType;
  }
  const cached = opts.revalidate ? etags.get(path) : undefined;
  if (cached) headers["If-None-Match"] = cached.etag;
  const response = await fetch(path, {
    method: opts.method || "GET",
    headers,
    body,
    credentials: "omit",
    cache: "no-store", // revalidation is ours (If-None-Match), not the HTTP cache's
  });
  if (response.status === 304 && cached) return cached.data;
  if (response.status === 401) {
    const problem = await response.json().catch(() => null); // problem+json, or a proxy's page
    const err = new ApiError(401, problem || "unauthorized");
    window.dispatchEvent(new CustomEvent("oil:unauthorized", { detail: { expired: err.expired } }));
    throw err;
  }
  const type = response.headers.get("content-type") || "";
  const data = type.includes("json") ? await response.json() : await response.text();
  if (!response.ok) throw new ApiError(response.status, data);
  const etag = response.headers.get("etag");
  if (opts.revalidate && etag) etags.set(path, { etag, data });
  return data;
}

/** "/v1/x" + encoded query (arrays repeat the key; null/undefined/"" are left out). */
export function withQuery(path, params) {
  const q = new URLSearchParams();
  for (const [key, value] of Object.entries(params)) {
    for (const v of Array.isArray(value) ? value : [value]) {
      if (v !== undefined && v !== null && v !== "") q.append(key, String(v));
    }
  }
  const s = q.toString();
  return s ? `${path}?${s}` : path;
}

export const enc = encodeURIComponent;
