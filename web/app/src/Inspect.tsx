/**
 * "Inspect" on the viewer page: the viewer core's section plane / slab, orthographic views
 * with their scale bar, surface shading with its raking light (web/src/section.ts) and the
 * evidence overlay (web/src/overlay.ts; disabled, with the reason, when the asset has no evidence
 * map). The panels sit in the side bar; the scale bar on the model.
 */

import { useEffect, useRef, type RefObject } from 'react';

import { EvidencePanel } from '../../src/overlay';
import { SectionPanel } from '../../src/section';
import type { ScaleInfo } from '../../src/units';
import type { Embedded } from './pages/ViewerPage';

export function Inspect({ embedded, box, scale }: { embedded: Embedded; box: RefObject<HTMLDivElement | null>; scale: ScaleInfo }) {
  const holder = useRef<HTMLDivElement>(null);
  const panels = useRef<{ section: SectionPanel; evidence: EvidencePanel } | null>(null);

  useEffect(() => {
    if (!box.current || !holder.current) return;
    const v = embedded.viewer;
    const section = new SectionPanel(box.current, v, scale, holder.current);
    const overlay = embedded.evidence;
    const evidence = new EvidencePanel(holder.current, v, overlay, scale);
    panels.current = { section, evidence };
    (window as unknown as { hnerfInspect?: unknown }).hnerfInspect = { section, overlay };
    return () => {
      section.root.remove();
      evidence.root.remove();
      box.current?.querySelector('.hv-scalebar')?.remove();
      void overlay.setOn(false);
    };
  }, [embedded]); // eslint-disable-line react-hooks/exhaustive-deps
  useEffect(() => {
    if (!panels.current) return;
    panels.current.section.scale = scale;
    panels.current.evidence.scale = scale;
  }, [scale]);

  return (
    <section className="inspect" aria-labelledby="inspect-title">
      <h2 id="inspect-title">Inspect</h2>
      <div ref={holder} className="inspect-tools" />
    </section>
  );
}
