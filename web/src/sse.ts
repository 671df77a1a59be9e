// Server-sent events read with fetch(): EventSource cannot send an Authorization header, so
// the stream is read as bytes and parsed here (the WHATWG "event stream" format: lines of
// `field: value`, events ended by a blank line).

import { call } from './api';

export interface SseEvent {
  event: string;
  data: string;
  id?: string;
}

/** A parser fed chunks of text; it calls `onEvent` once per complete event. */
export class SseParser {
  private buffer = '';
  private event = '';
  private data: string[] = [];
  private id?: string;

  constructor(private readonly onEvent: (e: SseEvent) => void) {}

  push(chunk: string): void {
    this.buffer += chunk;
    let newline: number;
    while ((newline = this.buffer.search(/\r\n|\r|\n/)) >= 0) {
      const line = this.buffer.slice(0, newline);
      const width = this.buffer.startsWith('\r\n', newline) ? 2 : 1;
      this.buffer = this.buffer.slice(newline + width);
      this.line(line);
    }
  }

  private line(line: string): void {
    if (line === '') {
      if (this.data.length > 0 || this.event) {
        this.onEvent({ event: this.event || 'message', data: this.data.join('\n'), id: this.id });
      }
      this.event = '';
      this.data = [];
      return;
    }
    if (line.startsWith(':')) return; // a comment (keep-alive)
    const colon = line.indexOf(':');
    const field = colon < 0 ? line : line.slice(0, colon);
    let value = colon < 0 ? '' : line.slice(colon + 1);
    if (value.startsWith(' ')) value = value.slice(1);
    if (field === 'event') this.event = value;
    else if (field === 'data') this.data.push(value);
    else if (field === 'id') this.id = value;
  }
}

/**
 * Reads the event stream at `url` until it ends, `signal` aborts, or `onEvent` returns true
 * (done). Resolves when the stream is over.
 */
export async function readEvents(
  url: string,
  onEvent: (e: SseEvent) => boolean | void,
  signal?: AbortSignal,
): Promise<void> {
  const response = await call(url, { headers: { Accept: 'text/event-stream' }, signal });
  const body = response.body;
  if (!body) return;
  const reader = body.pipeThrough(new TextDecoderStream()).getReader();
  let done = false;
  const parser = new SseParser((e) => {
    if (onEvent(e) === true) done = true;
  });
  try {
    while (!done) {
      const { value, done: ended } = await reader.read();
      if (ended) break;
      parser.push(value);
    }
  } finally {
    await reader.cancel().catch(() => undefined);
  }
}
