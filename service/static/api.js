// The FroD meshing API as the page uses it: requests with the API key, problem documents as
// errors, the event stream of a job.
//
// EventSource cannot send an Authorization header, so the event stream is read with fetch and
// parsed here; that also lets it resume with Last-Event-ID after a dropped connection.

const KEY_PREFIX = "frod.apiKey ";

/** An error response of the API: `problem` is its RFC 9457 problem document. */
export class ApiError extends Error {
  constructor(problem, status) {
    super(problem.detail || problem.title || `HTTP ${status}`);
    this.name = "ApiError";
    this.problem = problem;
    this.status = status;
  }
}

export class Api {
  /**
   * @param {string} origin - origin of the API ("" for the page's own).
   */
  constructor(origin = "") {
    this.origin = origin.replace(/\/+$/, "");
    // Keys are kept per API origin: a link pointing the page at another server never
    // gets the key of this one.
    this.storageKey = KEY_PREFIX + (this.origin || location.origin);
  }

  get key() {
    try {
      return sessionStorage.getItem(this.storageKey) || "";
    } catch {
      return "";
    }
  }

  set key(value) {
    try {
      if (value) sessionStorage.setItem(this.storageKey, value);
      else sessionStorage.removeItem(this.storageKey);
    } catch {
      // Storage may be off (private mode): the key then lasts as long as the page.
    }
    this.memoryKey = value;
  }

  /** Absolute URL of an API path (job links are paths). */
  url(path) {
    return new URL(path, this.origin || location.origin).href;
  }

  headers(extra = {}) {
    const headers = { ...extra };
    const key = this.key || this.memoryKey;
    if (key) headers.Authorization = `Bearer ${key}`;
    return headers;
  }

  /** fetch with the key; any non-2xx answer becomes an ApiError. */
  async request(path, { method = "GET", body, headers = {}, signal } = {}) {
    let response;
    try {
      response = await fetch(this.url(path), { method, body, signal, headers: this.headers(headers),
        mode: "cors", credentials: "omit", cache: "no-cache" });
    } catch (error) {
      if (error.name === "AbortError") throw error;
      throw new ApiError({ title: "Network error", detail: `Could not reach ${this.url(path)}: ${error.message}. ` +
        "If the API is on another origin, its FROD_CORS_ORIGINS must allow this page." }, 0);
    }
    if (!response.ok && response.status !== 304) {
      let problem;
      try {
        problem = await response.json();
      } catch {
        problem = { title: response.statusText || "Error", detail: `HTTP ${response.status}` };
      }
      throw new ApiError(problem, response.status);
    }
    return response;
  }

  async json(path, options) {
    return (await this.request(path, options)).json();
  }

  /** Submit a geometry document; resolves to the job document. */
  async submit(document, engine) {
    const query = new URLSearchParams({ engine });
    return this.json(`/v1/mesh-jobs?${query}`, {
      method: "POST", body: JSON.stringify(document),
      headers: { "Content-Type": "application/json" },
    });
  }

  /**
   * Read a body with progress: calls onProgress(received, total) (total may be 0).
   * Resolves to an ArrayBuffer.
   */
  async download(path, { onProgress, signal } = {}) {
    const response = await this.request(path, { signal });
    const total = Number(response.headers.get("Content-Length")) || 0;
    if (!response.body) return response.arrayBuffer();
    const reader = response.body.getReader();
    const chunks = [];
    let received = 0;
    for (;;) {
      const { done, value } = await reader.read();
      if (done) break;
      chunks.push(value);
      received += value.length;
      if (onProgress) onProgress(received, total);
    }
    const bytes = new Uint8Array(received);
    let offset = 0;
    for (const chunk of chunks) {
      bytes.set(chunk, offset);
      offset += chunk.length;
    }
    return bytes.buffer;
  }

  /**
   * Follow a job's event stream. Calls onEvent(name, data) for each `status`, `progress` or
   * `deleted` event; resolves once the job has ended (after its final status event).
   * A dropped connection is resumed after the server's retry delay with Last-Event-ID.
   */
  async follow(path, onEvent, { signal } = {}) {
    let lastId = null;
    let retryMs = 1000;
    let failures = 0;
    for (;;) {
      const headers = { Accept: "text/event-stream" };
      if (lastId !== null) headers["Last-Event-ID"] = lastId;
      let response;
      try {
        response = await this.request(path, { headers, signal });
      } catch (error) {
        if (error.name === "AbortError" || (error instanceof ApiError && error.status)) throw error;
        if (++failures > 5) throw error;
        await sleep(retryMs, signal);
        continue;
      }
      if (response.status === 204) return; // ended before the event we last saw
      let ended = false;
      try {
        for await (const event of readEvents(response.body)) {
          if (event.retry) retryMs = event.retry;
          if (event.id !== undefined) lastId = event.id;
          if (!event.name) continue;
          failures = 0;
          const data = event.data ? JSON.parse(event.data) : null;
          onEvent(event.name, data);
          if (event.name === "deleted" ||
              (event.name === "status" && ["succeeded", "failed", "canceled"].includes(data.status))) {
            ended = true;
          }
        }
      } catch (error) {
        if (error.name === "AbortError") throw error;
      }
      if (ended) return;
      if (++failures > 5) throw new ApiError({ title: "Event stream lost", detail: "The job's event stream kept breaking off." }, 0);
      await sleep(retryMs, signal);
    }
  }
}

function sleep(ms, signal) {
  return new Promise((resolve, reject) => {
    const timer = setTimeout(resolve, ms);
    signal?.addEventListener("abort", () => {
      clearTimeout(timer);
      reject(new DOMException("aborted", "AbortError"));
    }, { once: true });
  });
}

/** Parse a text/event-stream body: yields {name, data, id, retry} per event. */
async function* readEvents(body) {
  const reader = body.pipeThrough(new TextDecoderStream()).getReader();
  let buffer = "";
  let event = {};
  for (;;) {
    const { done, value } = await reader.read();
    if (done) return;
    buffer += value;
    let newline;
    while ((newline = buffer.search(/\r\n|\r|\n/)) >= 0) {
      const line = buffer.slice(0, newline);
      buffer = buffer.slice(newline + (buffer.startsWith("\r\n", newline) ? 2 : 1));
      if (line === "") {
        if (event.name || event.data !== undefined || event.retry) yield event;
        event = {};
        continue;
      }
      if (line.startsWith(":")) continue;
      const colon = line.indexOf(":");
      const field = colon < 0 ? line : line.slice(0, colon);
      let value = colon < 0 ? "" : line.slice(colon + 1);
      if (value.startsWith(" ")) value = value.slice(1);
      if (field === "event") event.name = value;
      else if (field === "data") event.data = event.data === undefined ? value : `${event.data}\n${value}`;
      else if (field === "id") event.id = value;
      else if (field === "retry" && /^\d+$/.test(value)) event.retry = Number(value);
    }
  }
}
