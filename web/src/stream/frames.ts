// The binary sample frames of a session's WebSocket: the decoder of the format that
// docs/streaming.md specifies under "Messages from the server", item 2 "Sample frames" (MLF1),
// little-endian:
//
//   offset  type       field
//   0       u32        magic 0x31464C4D ("MLF1")
//   4       u32        C, columns per row (= hello.columns.length)
//   8       u64        index of the first sample in this frame
//   16      u32        N, rows in this frame
//   20      u32        frames dropped for this viewer so far
//   24      f64 × N·C  the rows, row-major
//
// The rows are not copied: offset 24 is 8-byte aligned, so they are one Float64Array over the
// message's ArrayBuffer (docs/streaming.md, "Why binary").

export const MLF1_MAGIC = 0x31464c4d;
export const MLF1_HEADER_BYTES = 24;

export interface Frame {
  columns: number;        // C
  firstSample: number;    // the index of the first row's sample
  rows: number;           // N
  framesDropped: number;  // for this viewer so far (the gap before this frame is their samples)
  data: Float64Array;     // N·C values, row-major, a view of the message's buffer
}

/** The frame in `buf`, or null when it is not a whole MLF1 frame (wrong magic, too short). */
export function decodeFrame(buf: ArrayBuffer): Frame | null {
  if (buf.byteLength < MLF1_HEADER_BYTES) return null;
  const dv = new DataView(buf);
  if (dv.getUint32(0, true) !== MLF1_MAGIC) return null;
  const columns = dv.getUint32(4, true);
  const firstSample = Number(dv.getBigUint64(8, true));
  const rows = dv.getUint32(16, true);
  const framesDropped = dv.getUint32(20, true);
  if (buf.byteLength < MLF1_HEADER_BYTES + 8 * rows * columns) return null;
  return { columns, firstSample, rows, framesDropped, data: new Float64Array(buf, MLF1_HEADER_BYTES, rows * columns) };
}
