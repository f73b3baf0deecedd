// A simple schematic of each simulated rig (inline SVG).

const common = `<defs><marker id="arr" viewBox="0 0 10 10" refX="5" refY="5" markerWidth="6" markerHeight="6" orient="auto-start-reverse"><path d="M0,0 L10,5 L0,10 z" fill="#b00020"/></marker></defs>`;

function coil(x: number, y: number, w: number, h: number): string {
  let turns = '';
  for (let i = 1; i < 7; i++) turns += `<line x1="${x + (i * w) / 7}" y1="${y}" x2="${x + (i * w) / 7}" y2="${y + h}" stroke="#8a5a00" stroke-width="2"/>`;
  return `<rect x="${x}" y="${y}" width="${w}" height="${h}" rx="4" fill="#e8b04a" stroke="#8a5a00"/>${turns}`;
}

function gapArrow(x: number, y1: number, y2: number, label: string): string {
  return `<line x1="${x}" y1="${y1}" x2="${x}" y2="${y2}" stroke="#b00020" stroke-width="1.5" marker-start="url(#arr)" marker-end="url(#arr)"/>
  <text x="${x + 6}" y="${(y1 + y2) / 2 + 4}" font-size="12" fill="#b00020">${label}</text>`;
}

const SVG: Record<string, string> = {
  'cauca-lowcost': `<svg viewBox="0 0 240 170" role="img" aria-labelledby="sch-t"><title id="sch-t">Cauca low-cost rig: a coil above a steel ball; the gap is measured from the coil down to the ball; the ball rests on a floor 8 mm below</title>${common}
    <rect x="60" y="8" width="120" height="10" fill="#9aa3ad"/>
    ${coil(80, 18, 80, 34)}
    <text x="120" y="40" font-size="11" text-anchor="middle" fill="#3d2a00">coil L, R</text>
    <circle cx="120" cy="100" r="18" fill="#7d8791" stroke="#3b4148"/>
    <text x="150" y="104" font-size="11" fill="#333">ball m</text>
    ${gapArrow(50, 52, 82, 'gap z')}
    <line x1="80" y1="140" x2="160" y2="140" stroke="#3b4148" stroke-width="3"/>
    <text x="120" y="158" font-size="11" text-anchor="middle" fill="#333">floor (gap_max)</text>
    <text x="200" y="60" font-size="11" fill="#1f63b4">sensor</text><line x1="196" y1="64" x2="140" y2="96" stroke="#1f63b4" stroke-dasharray="3 2"/>
    <text x="6" y="165" font-size="10" fill="#555">u: duty 0–1 → amplifier → coil</text></svg>`,
  'ecp-730': `<svg viewBox="0 0 240 170" role="img" aria-labelledby="sch-t"><title id="sch-t">ECP 730: a magnet disc on a glass rod above a drive coil; the gap is the disc's height above the coil</title>${common}
    <rect x="117" y="6" width="6" height="140" fill="#cfe3f5" stroke="#7aa6cc"/>
    <rect x="80" y="56" width="80" height="14" rx="3" fill="#c0392b" stroke="#7b1d14"/>
    <text x="166" y="67" font-size="11" fill="#333">magnet m</text>
    ${coil(70, 130, 100, 26)}
    <text x="120" y="147" font-size="11" text-anchor="middle" fill="#3d2a00">drive coil</text>
    ${gapArrow(56, 70, 130, 'gap y')}
    <text x="180" y="120" font-size="11" fill="#1f63b4">laser</text><line x1="178" y1="114" x2="160" y2="70" stroke="#1f63b4" stroke-dasharray="3 2"/>
    <text x="6" y="14" font-size="10" fill="#555">u: coil voltage (V)</text></svg>`,
  'quanser-maglev': `<svg viewBox="0 0 240 170" role="img" aria-labelledby="sch-t"><title id="sch-t">Quanser MagLev: an electromagnet above a steel ball on a post; the gap is from the magnet face to the ball</title>${common}
    <rect x="60" y="8" width="120" height="10" fill="#9aa3ad"/>
    ${coil(85, 18, 70, 44)}
    <rect x="112" y="62" width="16" height="6" fill="#555"/>
    <text x="120" y="44" font-size="11" text-anchor="middle" fill="#3d2a00">coil i</text>
    <circle cx="120" cy="104" r="14" fill="#7d8791" stroke="#3b4148"/>
    <text x="142" y="108" font-size="11" fill="#333">ball m</text>
    ${gapArrow(50, 68, 90, 'gap x')}
    <rect x="116" y="118" width="8" height="30" fill="#3b4148"/>
    <text x="132" y="144" font-size="11" fill="#333">post</text>
    <text x="190" y="80" font-size="11" fill="#1f63b4">optical</text><line x1="188" y1="84" x2="134" y2="102" stroke="#1f63b4" stroke-dasharray="3 2"/>
    <text x="6" y="165" font-size="10" fill="#555">u: coil voltage 0–20 V</text></svg>`,
};

export function schematic(preset: string): string {
  return SVG[preset] ?? '';
}
