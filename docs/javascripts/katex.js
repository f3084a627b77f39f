// Render the pages' math ($...$ and $$...$$, marked by pymdownx.arithmatex as .arithmatex) with the KaTeX
// served with the site (docs/assets/katex): nothing is loaded from outside, so it works offline.
// document$ is mkdocs-material's page-load observable (also for its instant navigation).
function renderMath() {
  document.querySelectorAll(".arithmatex").forEach(function (el) {
    renderMathInElement(el, {
      delimiters: [
        { left: "\\(", right: "\\)", display: false },
        { left: "\\[", right: "\\]", display: true },
      ],
      throwOnError: false,
    });
  });
}
if (typeof document$ !== "undefined") {
  document$.subscribe(renderMath);
} else {
  document.addEventListener("DOMContentLoaded", renderMath);
}
