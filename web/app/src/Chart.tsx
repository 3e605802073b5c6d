/** A live line chart (uPlot): x = training step, one series. Redraws at most four times a second. */

import 'uplot/dist/uPlot.min.css';

import { useEffect, useRef } from 'react';
import uPlot from 'uplot';

export function Chart({ title, xs, ys, version, color, unit }: {
  title: string; xs: number[]; ys: number[]; version: number; color: string; unit?: string;
}) {
  const box = useRef<HTMLDivElement>(null);
  const plot = useRef<uPlot | null>(null);
  const last = useRef(0);
  const timer = useRef<number | undefined>(undefined);

  useEffect(() => {
    const el = box.current!;
    const width = () => Math.max(200, el.clientWidth);
    const opts: uPlot.Options = {
      width: width(), height: 180, legend: { show: false },
      scales: { x: { time: false } },
      axes: [{ label: 'step', stroke: '#aaa', grid: { stroke: '#333' } },
        { label: unit ?? '', stroke: '#aaa', grid: { stroke: '#333' }, size: 56 }],
      series: [{}, { label: title, stroke: color, width: 2, points: { show: false } }],
    };
    plot.current = new uPlot(opts, [[], []], el);
    const ro = new ResizeObserver(() => plot.current?.setSize({ width: width(), height: 180 }));
    ro.observe(el);
    return () => {
      ro.disconnect();
      window.clearTimeout(timer.current);
      plot.current?.destroy();
      plot.current = null;
    };
  }, [title, color, unit]);

  useEffect(() => {
    const draw = () => {
      last.current = performance.now();
      timer.current = undefined;
      plot.current?.setData([xs.slice(), ys.slice()]);
    };
    if (timer.current !== undefined) return;
    const wait = 250 - (performance.now() - last.current);
    if (wait <= 0) draw();
    else timer.current = window.setTimeout(draw, wait);
  }, [xs, ys, version]);

  const latest = ys.length ? ys[ys.length - 1] : null;
  return (
    <figure className="chart" data-points={ys.length} aria-label={`${title} curve`}>
      <figcaption>{title}: <strong>{latest === null ? '–' : latest.toFixed(unit === 'dB' ? 2 : 4)}</strong> {unit ?? ''}
        <span className="muted small"> ({ys.length} points)</span></figcaption>
      <div ref={box} role="img" aria-label={`${title} against training step`} />
    </figure>
  );
}
