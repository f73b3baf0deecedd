// Typed element lookups: the element a page built (or index.html holds), checked to be of the
// type the code needs, or a clear error naming what was looked for and what was found.

/** An element class such as HTMLSelectElement (its constructor, for `instanceof`). */
export type ElementType<T extends HTMLElement> = { prototype: T; new (): T };

function checked<T extends HTMLElement>(found: Element | null, type: ElementType<T>, what: string): T {
  if (found instanceof type) return found;
  const name = (type as unknown as { name: string }).name;
  throw new Error(`the page has no ${name} ${what}${found ? ` (found <${found.tagName.toLowerCase()}>)` : ''}`);
}

/** The element with this id, under `root` (default: the document), which must be a `type`. */
export function byId<T extends HTMLElement>(id: string, type: ElementType<T>, root?: ParentNode): T {
  const found = root ? root.querySelector(`#${CSS.escape(id)}`) : document.getElementById(id);
  return checked(found, type, `#${id}`);
}

/** The first element under `root` that matches `selector`, which must be a `type`. */
export function find<T extends HTMLElement>(root: ParentNode, selector: string, type: ElementType<T>): T {
  return checked(root.querySelector(selector), type, `"${selector}"`);
}
