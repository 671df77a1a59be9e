// Uploads with the tus 1.0 protocol (tus-js-client): chunks of 8 MiB, and resume: the client
// remembers each file's upload URL in localStorage under a fingerprint of the file (name,
// size, modification time), so after a reload or a broken connection the same file resumes
// where the server says it stopped.

import * as tus from 'tus-js-client';

import { authHeaders, getJson, urls } from './api';

export const CHUNK_BYTES = 8 * 1024 * 1024;

export interface UploadProgress {
  sent: number;
  total: number;
  /** Bytes per second over the last few seconds. */
  speed: number;
  resumed: boolean;
}

export interface UploadHandlers {
  onProgress: (p: UploadProgress) => void;
  onDone: (recording: string | null) => void;
  /** `status`: the HTTP status when the server refused (401, 403, 413, …). */
  onError: (message: string, status?: number) => void;
}

/** Starts uploading `file`, resuming a previous upload of the same file; returns the abort. */
export function startUpload(file: File, handlers: UploadHandlers): () => void {
  let resumed = false;
  let recording: string | null = null;
  const samples: [number, number][] = [];
  const upload = new tus.Upload(file, {
    endpoint: new URL(urls.uploads, location.href).href,
    chunkSize: CHUNK_BYTES,
    retryDelays: [0, 1000, 3000, 5000, 10000],
    metadata: { filename: file.name, filetype: file.type || 'application/octet-stream' },
    // A fresh token on every request (a sign-in in another tab must not break the upload).
    onBeforeRequest: (req) => {
      for (const [k, v] of Object.entries(authHeaders())) req.setHeader(k, v);
    },
    onAfterResponse: (_req, res) => {
      const id = res.getHeader('Roadtruth-Recording');
      if (id) recording = id;
    },
    removeFingerprintOnSuccess: true,
    onProgress: (sent, total) => {
      const now = performance.now();
      samples.push([now, sent]);
      while (samples.length > 2 && now - samples[0][0] > 3000) samples.shift();
      const [t0, b0] = samples[0];
      const speed = now > t0 ? ((sent - b0) * 1000) / (now - t0) : 0;
      handlers.onProgress({ sent, total, speed, resumed });
    },
    onSuccess: async () => {
      if (!recording && upload.url) {
        // The header may be hidden by a proxy; the upload's status names the recording too.
        try {
          const id = upload.url.split('/').pop() ?? '';
          const status = await getJson<{ recording?: string | null; recording_id?: string | null }>(urls.upload(id));
          recording = status.recording ?? status.recording_id ?? null;
        } catch {
          recording = null;
        }
      }
      handlers.onDone(recording);
    },
    onError: (error) => handlers.onError(describe(error), (error as tus.DetailedError).originalResponse?.getStatus()),
  });
  void upload.findPreviousUploads().then((previous) => {
    if (previous.length > 0) {
      resumed = true;
      upload.resumeFromPreviousUpload(previous[0]);
    }
    upload.start();
  });
  return () => void upload.abort();
}

function describe(error: Error): string {
  const detailed = error as tus.DetailedError;
  const res = detailed.originalResponse;
  if (res) {
    const body = res.getBody();
    try {
      const problem = JSON.parse(body);
      return `${res.getStatus()}: ${problem.detail ?? problem.title ?? body}`;
    } catch {
      return `${res.getStatus()}: ${body || error.message}`;
    }
  }
  return error.message;
}
