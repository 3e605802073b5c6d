/**
 * How good the result is: the held-out PSNR / SSIM / LPIPS (photos the model never trained on),
 * the plain-language verdict with advice when it is poor, and the strip of held-out photos beside
 * their renders (each pair: the photo left, the model right). On the job page and the viewer page.
 */

import type { Evaluation } from './api';

const GOOD: Record<string, string> = { good: 'verdict-good', fair: 'verdict-fair', poor: 'verdict-poor', failed: 'verdict-failed' };

export function Results({ evaluation, jobId, compact = false }: { evaluation: Evaluation | null; jobId: string; compact?: boolean }) {
  if (!evaluation) return null;
  const m = evaluation.metrics;
  const v = evaluation.verdict;
  return (
    <section className={`results ${GOOD[v.label] ?? ''}${compact ? ' compact' : ''}`} aria-labelledby="results-title" data-testid="results">
      <h2 id="results-title">How good is it?</h2>
      <p className="verdict" data-testid="verdict"><strong>{v.text}</strong></p>
      {m ? (
        <table className="metrics" data-testid="held-out-metrics">
          <caption className="small muted">
            On {evaluation.views} {evaluation.held_out ? 'held-out photo' : 'photo'}{evaluation.views === 1 ? '' : 's'}
            {evaluation.held_out ? ' the model never trained on' : ' (also trained on)'}
            {evaluation.width ? `, at ${evaluation.width}×${evaluation.height} px` : ''}
          </caption>
          <thead><tr><th scope="col">PSNR (higher is better)</th><th scope="col">SSIM (up to 1)</th><th scope="col">LPIPS (lower is better)</th></tr></thead>
          <tbody><tr>
            <td data-testid="psnr">{m.psnr.toFixed(2)} dB</td><td data-testid="ssim">{m.ssim.toFixed(3)}</td><td data-testid="lpips">{m.lpips.toFixed(3)}</td>
          </tr></tbody>
        </table>
      ) : null}
      {v.advice.length ? (
        <>
          <h3>To make it better</h3>
          <ul className="advice-list">{v.advice.map((a, i) => <li key={i}>{a}</li>)}</ul>
        </>
      ) : null}
      {evaluation.pairs.length ? (
        <>
          <h3>Held-out photos (left) beside the model (right)</h3>
          <ul className="strip" aria-label="held-out photos beside renders">
            {evaluation.pairs.map((p, i) => (
              <li key={i}>
                <img src={`/api/jobs/${jobId}/evaluation/${i}`} alt={`held-out photo ${p.name} beside the model's render`} loading="lazy" />
                <span className="small muted">{p.name}: {p.psnr.toFixed(2)} dB</span>
              </li>
            ))}
          </ul>
        </>
      ) : null}
    </section>
  );
}
