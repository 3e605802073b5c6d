/**
 * What a job is doing and how long it has left: one bar for the whole job and one for its stage,
 * each with its fraction and ETA (from the rates the worker measured), the list of stages with
 * their seconds (done), ETA (running) or planned time (pending); then the plan: every setting
 * the platform chose from the photos and the machine, and why (or "as given").
 */

import { formatEta, STAGE_LABELS, type Job, type Plan } from './api';
import { Bar } from './components';

export interface TrainLive {
  step: number;
  totalSteps: number;
  elapsed: number | null;
  budget: number | null;
  trainStage: string;
}

function pct(f: number | undefined | null): string {
  return `${Math.round(100 * Math.max(0, Math.min(1, f ?? 0)))} %`;
}

export function JobProgressPanel({ job, live }: { job: Job; live: TrainLive }) {
  const p = job.progress ?? {};
  const stages = p.stages ?? [];
  const name = p.stage_name ?? (p.stage ?? job.kind).split(':')[0];
  const index = stages.findIndex((s) => s.name === name);
  const running = job.state === 'running';
  const label = STAGE_LABELS[name] ?? name;
  const detail = p.detail ? ` (${p.detail})` : '';
  const training = name === 'train' && running;
  return (
    <section className="progress-panel" aria-label="Progress">
      <div className="progress-row">
        <span className="progress-label">Overall: <strong data-testid="overall-fraction">{pct(p.fraction)}</strong>
          {job.state === 'done' ? ' – finished' : <> – <span data-testid="overall-eta">{running || job.state === 'queued' ? `about ${formatEta(p.eta)} left` : job.state}</span></>}</span>
        <Bar fraction={p.fraction ?? 0} label="overall progress" />
      </div>
      {job.state !== 'done' && name && name !== 'queued' && name !== 'done' ? (
        <div className="progress-row">
          <span className="progress-label">
            {index >= 0 ? `Stage ${index + 1} of ${stages.length}: ` : 'Stage: '}
            <strong data-testid="stage">{label}</strong>{detail} – <span data-testid="stage-fraction">{pct(p.stage_fraction)}</span>
            {' – '}<span data-testid="stage-eta">{formatEta(p.stage_eta)} left</span>
          </span>
          <Bar fraction={p.stage_fraction ?? 0} label={`${label} progress`} />
        </div>
      ) : null}
      {training ? (
        <p className="small muted" data-testid="train-status">
          Step <strong data-testid="step">{live.step}</strong>
          {live.budget ? ` · ${formatEta(live.elapsed)} of ${formatEta(live.budget)} trained (the budget sets the length, not a step count)`
            : live.totalSteps ? ` of ${live.totalSteps}` : ''}
          {live.trainStage ? ` · ${live.trainStage}` : ''}
        </p>
      ) : null}
      {stages.length > 1 ? (
        <ol className="stage-list" aria-label="Stages">
          {stages.map((s) => (
            <li key={s.name} className={`stage-${s.state}`} data-stage={s.name}>
              <span>{STAGE_LABELS[s.name] ?? s.name}</span>{' '}
              <span className="muted small">
                {s.state === 'done' ? `done in ${formatEta(s.seconds)}`
                  : s.state === 'running' ? `running ${formatEta(s.seconds)}, ${formatEta(s.eta)} left`
                    : s.estimate != null ? `planned ${formatEta(s.estimate)}` : 'waiting'}
              </span>
            </li>
          ))}
        </ol>
      ) : null}
    </section>
  );
}

function value(v: unknown): string {
  if (typeof v === 'number') return Number.isInteger(v) ? String(v) : v.toFixed(2);
  return String(v);
}

const NAMES: Record<string, string> = {
  budget: 'Time budget (min)', max_size: 'Capture image size (px)', max_features: 'Features per photo', matcher: 'Matching',
  preset: 'Preset', downscale: 'Training downscale', minutes: 'Training (min)',
};

export function PlanPanel({ plan }: { plan: Plan | null }) {
  if (!plan?.choices?.length) return null;
  const t = plan.training;
  return (
    <details className="plan" open>
      <summary>What was chosen, and why{t ? `: ${t.preset}, ${t.width}×${t.height} px, ${t.minutes == null ? 'a step count' : `${value(t.minutes)} min`} of training` : ''}</summary>
      <dl data-testid="plan">
        {plan.choices.map((c) => (
          <div key={c.name} className="choice">
            <dt>{NAMES[c.name] ?? c.name}: <strong>{value(c.value)}</strong>{c.given ? ' (yours)' : ''}</dt>
            <dd className="muted small">{c.why}</dd>
          </div>
        ))}
      </dl>
      {plan.views ? <p className="small muted">{plan.views.train} photos train the model; {plan.views.held_out} are held
        out to check it on views it never saw.</p> : null}
    </details>
  );
}
