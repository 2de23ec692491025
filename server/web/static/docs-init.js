// Swagger UI for /docs, started from a file (the page's CSP forbids inline scripts).
const root = document.getElementById("swagger-ui");
window.ui = window.SwaggerUIBundle({
  url: root.dataset.openapi,
  dom_id: "#swagger-ui",
  deepLinking: true,
  validatorUrl: null, // no request to a public validator
  layout: "BaseLayout",
});
