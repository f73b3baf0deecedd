// Documents built field by field: each field names its place by a dotted path (its data-path,
// e.g. "controller.parameters.Kp"), the path the server's issues name too.

/** Sets `v` at the dotted `path` of `obj`, making the objects on the way. */
export function setPath(obj: object, path: string, v: unknown): void {
  const parts = path.split('.');
  let o = obj as Record<string, unknown>;
  for (let i = 0; i < parts.length - 1; i++) o = (o[parts[i]] ??= {}) as Record<string, unknown>;
  o[parts[parts.length - 1]] = v;
}
