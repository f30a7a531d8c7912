// charts.js — the caregiver's two charts, drawn by Chart.js: the goal
// distribution (horizontal bars, updated each step) and belief entropy /
// top-goal confidence over the steps (lines). Only the parts of Chart.js that
// these use are registered, to keep the bundle small. Animation is off: the
// charts update every step and moving bars are hard to read for some people.
// Each canvas also gets a text alternative (aria-label); the same numbers are
// in a visible table next to the chart.

import {
  Chart, BarController, BarElement, LineController, LineElement, PointElement,
  CategoryScale, LinearScale, Tooltip, Legend,
} from 'chart.js';

Chart.register(BarController, BarElement, LineController, LineElement, PointElement, CategoryScale, LinearScale, Tooltip, Legend);

const INK = '#111';
const GRID = '#bbb';

function baseFont() {
  // Follow the page's root font size, so the charts scale with the text.
  const px = parseFloat(getComputedStyle(document.documentElement).fontSize) || 16;
  return { size: Math.round(px * 0.9), family: 'system-ui, sans-serif' };
}

export function goalChart(canvas) {
  Chart.defaults.color = INK;
  const chart = new Chart(canvas, {
    type: 'bar',
    data: { labels: [], datasets: [{ label: 'Probability (%)', data: [], backgroundColor: '#1f4e99', borderColor: INK, borderWidth: 1 }] },
    options: {
      indexAxis: 'y',
      animation: false,
      responsive: true,
      maintainAspectRatio: false,
      plugins: { legend: { display: false }, tooltip: { callbacks: { label: (c) => `${c.parsed.x}%` } } },
      scales: {
        x: { min: 0, max: 100, ticks: { font: baseFont(), callback: (v) => v + '%' }, grid: { color: GRID }, title: { display: true, text: 'probability', font: baseFont() } },
        y: { ticks: { font: baseFont() }, grid: { display: false } },
      },
    },
  });
  return {
    chart,
    update(goals) {
      chart.data.labels = goals.map((g) => g.text || g.goal);
      chart.data.datasets[0].data = goals.map((g) => Math.round((g.probability || 0) * 1000) / 10);
      chart.update('none');
      // What the chart shows, readable by tests and tools.
      canvas.dataset.labels = JSON.stringify(chart.data.labels);
      canvas.dataset.values = JSON.stringify(chart.data.datasets[0].data);
      canvas.setAttribute('aria-label', 'Goal probabilities: ' +
        (goals.length ? goals.map((g) => `${g.text || g.goal} ${Math.round((g.probability || 0) * 100)}%`).join(', ') : 'no data yet'));
    },
  };
}

export function entropyChart(canvas) {
  const chart = new Chart(canvas, {
    type: 'line',
    data: {
      labels: [],
      datasets: [
        { label: 'Uncertainty: goal entropy (bits)', data: [], yAxisID: 'y', borderColor: '#7a1f00', backgroundColor: '#7a1f00', borderWidth: 3, pointStyle: 'triangle', pointRadius: 5, borderDash: [8, 4] },
        { label: 'Confidence: top goal (%)', data: [], yAxisID: 'y1', borderColor: '#1f4e99', backgroundColor: '#1f4e99', borderWidth: 3, pointStyle: 'circle', pointRadius: 4 },
      ],
    },
    options: {
      animation: false,
      responsive: true,
      maintainAspectRatio: false,
      interaction: { mode: 'index', intersect: false },
      plugins: { legend: { labels: { font: baseFont(), usePointStyle: true } } },
      scales: {
        x: { title: { display: true, text: 'step', font: baseFont() }, ticks: { font: baseFont() }, grid: { color: GRID } },
        y: { position: 'left', min: 0, title: { display: true, text: 'entropy (bits)', font: baseFont() }, ticks: { font: baseFont() }, grid: { color: GRID } },
        y1: { position: 'right', min: 0, max: 100, title: { display: true, text: 'top goal %', font: baseFont() }, ticks: { font: baseFont() }, grid: { display: false } },
      },
    },
  });
  return {
    chart,
    update(series) {
      chart.data.labels = series.map((s) => String(s.step));
      chart.data.datasets[0].data = series.map((s) => (s.entropy == null ? null : Math.round(s.entropy * 1000) / 1000));
      chart.data.datasets[1].data = series.map((s) => (s.top == null ? null : Math.round(s.top * 1000) / 10));
      chart.update('none');
      canvas.dataset.points = String(series.length);
      const last = series[series.length - 1];
      canvas.setAttribute('aria-label', last
        ? `Belief over ${series.length} updates; now entropy ${last.entropy?.toFixed(2)} bits, top goal ${Math.round((last.top || 0) * 100)}%`
        : 'Belief over time: no data yet');
    },
  };
}
