// Building DOM nodes without innerHTML: every text from the API or a file goes in as text.

/**
 * h("td", {class: "x", dataset: {k: "v"}}, "text", child, ...) -> element.
 * Attributes named on* are refused: behaviour is attached with addEventListener only.
 */
export function h(tag, attributes = {}, ...children) {
  const element = document.createElement(tag);
  for (const [name, value] of Object.entries(attributes || {})) {
    if (value === undefined || value === null || value === false) continue;
    if (name.startsWith("on")) throw new Error(`h(): use addEventListener, not ${name}`);
    if (name === "dataset") Object.assign(element.dataset, value);
    else if (name === "class") element.className = value;
    else element.setAttribute(name, value === true ? "" : String(value));
  }
  for (const child of children.flat()) {
    if (child === undefined || child === null || child === false) continue;
    element.append(child instanceof Node ? child : document.createTextNode(String(child)));
  }
  return element;
}

/** A number for people: thousands grouped, at most `digits` significant digits. */
export function formatNumber(value, digits = 4) {
  if (value === null || value === undefined) return "–";
  if (!Number.isFinite(value)) return String(value);
  if (Number.isInteger(value)) return value.toLocaleString("en-US");
  return (+value.toPrecision(digits)).toLocaleString("en-US", { maximumSignificantDigits: digits });
}

/** A share in [0, 1] as a percentage. */
export function formatShare(value) {
  if (value === null || value === undefined) return "–";
  return `${(100 * value).toPrecision(3)} %`;
}
